"""Whole-run metrics on constructed results with known answers."""

from types import SimpleNamespace

import numpy as np
import pytest

from studies.metrics import path_metrics, whole_run_metrics

H = 0.002
T = np.arange(0, 6.0 + H / 2, H)


def result(servo_error, u=None, upper=(1.0, 1.0)):
    u = np.zeros((T.size, 2)) if u is None else u
    return SimpleNamespace(t=T, servo_error=servo_error, u=u, upper=np.asarray(upper, float))


def line(t, v=0.05):
    """A straight path along x at v (m/s)."""
    t = np.atleast_1d(t)
    return np.stack([v * t, np.zeros_like(t)], axis=1)


def test_a_point_following_the_path_late_by_a_tenth_of_a_second():
    p = line(T - 0.1)
    m = path_metrics(result(p - line(T)), line)
    assert m["lag_mean_late"] == pytest.approx(0.1, abs=1e-9)
    assert m["lag_max_late"] == pytest.approx(0.1, abs=1e-9)
    assert m["contour_max_late"] < 1e-12  # on the path, only late


def test_a_point_beside_the_path_has_contour_error_and_no_lag():
    s = np.zeros((T.size, 2))
    s[:, 1] = 0.01
    m = path_metrics(result(s), line)
    assert m["contour_max_late"] == pytest.approx(0.01, rel=1e-9)
    assert m["contour_rms_late"] == pytest.approx(0.01, rel=1e-9)
    assert abs(m["lag_mean_late"]) < 1e-9


def test_norms_ise_total_variation_and_time_at_limit():
    s = np.zeros((T.size, 2))
    s[:, 0], s[:, 1] = 0.003, 0.004  # ||s|| = 5 mm
    u = np.zeros((T.size, 2))
    u[:, 0] = np.where(T < 3.0, 1.0, -1.0)  # at the limit all along, one jump of 2 N m
    u[-1] = np.nan  # the last sample has no applied torque
    m = whole_run_metrics(result(s, u))
    assert m["norm_max_late"] == pytest.approx(0.005) and m["norm_rms_late"] == pytest.approx(0.005)
    assert m["ise"] == pytest.approx(0.005**2 * (T.size - 1) * H)
    assert m["u1_tv"] == pytest.approx(2.0) and m["u2_tv"] == 0.0 and m["u_tv"] == pytest.approx(2.0)
    assert m["u1_time_at_limit"] == pytest.approx((T.size - 1) * H)
    assert m["u2_time_at_limit"] == 0.0


def test_a_point_resting_on_a_resting_reference_has_no_lag():
    """Every point of a reference at rest is equally near: the lag is taken to the one at ``t``."""

    def still(t):
        return line(np.minimum(np.atleast_1d(t), 1.0))  # moves until 1 s, then rests

    m = path_metrics(result(np.zeros((T.size, 2))), still)
    assert m["lag_max_late"] == 0.0 and m["lag_mean_late"] == 0.0 and m["contour_max_late"] == 0.0


@pytest.mark.parametrize("case", ["C", "B"])
def test_compiled_nearest_point_search_is_the_numpy_reference(case):
    """On a seed run (the arctan's rests and its fast middle): contour and lag per sample as the reference."""
    from bundled import run_setup

    from reduction import simulate
    from reduction.registry import get_strategy
    from studies._path_kernels import nearest_on_path
    from studies.metrics import LAG_TIE, nearest_on_path_reference

    kw = run_setup("seed_cases", case, duration=8.0)
    res = simulate(kw, strategy=get_strategy("seed" if case == "C" else "none")())
    r = kw.servo.reference(res.t)[0][:, :2]
    p = r + res.servo_error[:, :2]
    late = np.nonzero(res.t >= 2.0)[0]
    got = nearest_on_path(r, np.ascontiguousarray(p), res.t, late, 1000, 500, LAG_TIE)
    ref = nearest_on_path_reference(r, p, res.t, late, 1000, 500)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-9)
    assert np.abs(ref[1]).max() > 1e-3 and ref[0].max() > 1e-4  # lags and contour errors to reproduce


def test_compiled_nearest_point_search_is_the_numpy_reference_in_space():
    """A 3-D helix tracked with a lag and an offset: the compiled search agrees with the reference per sample."""
    from studies._path_kernels import nearest_on_path
    from studies.metrics import LAG_TIE, nearest_on_path_reference

    t = np.linspace(0.0, 4.0, 2001)
    helix = lambda s: np.column_stack([0.3 * np.cos(s), 0.3 * np.sin(s), 0.05 * s])  # noqa: E731
    r = helix(t)
    p = helix(t - 0.05 * np.sin(t) ** 2) + np.array([0.0, 0.0, 2e-3]) * np.cos(3 * t)[:, None]
    late = np.nonzero(t >= 1.0)[0]
    got = nearest_on_path(r, np.ascontiguousarray(p), t, late, 200, 100, LAG_TIE)
    ref = nearest_on_path_reference(r, p, t, late, 200, 100)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-9)
    assert ref[1].max() > 0.04 and ref[0].max() > 1e-3  # lags and a contour error out of the helix's plane
