"""The pick-and-place cycle (:mod:`dynamics.pick_and_place`) and the 3-D forms of the point-to-point paths."""

import numpy as np
import pytest

from dynamics import PickAndPlacePath, QuinticPath, SinusoidPath, make_path
from dynamics.errors import ParameterError

PATH = PickAndPlacePath(center=(0.1, -0.05, -0.85), heading=30.0, cycle_time=0.6, t_start=0.2, cycles=2)


def test_the_cycle_visits_its_corners_at_rest_and_returns():
    bounds = PATH.segment_times()
    corners = PATH.corners()
    for c in range(2):
        times = PATH.t_start + c * PATH.cycle_time + bounds
        r, rd, rdd = PATH.evaluate(times)
        np.testing.assert_allclose(r, corners, atol=1e-15)
        np.testing.assert_allclose(rd, 0.0, atol=1e-12)
        np.testing.assert_allclose(rdd, 0.0, atol=1e-9)
    assert np.isclose(np.linalg.norm(corners[2] - corners[1]), 0.305)
    assert np.isclose(corners[1, 2] - corners[0, 2], 0.025)
    assert np.isclose(np.degrees(np.arctan2(*(corners[3] - corners[0])[1::-1])), 30.0)
    r, rd, _ = PATH.evaluate(np.array([0.0, 0.1, PATH.t_end, PATH.t_end + 1.0]))
    np.testing.assert_allclose(r, np.tile(corners[0], (4, 1)), atol=1e-15)
    assert not rd.any()


def test_derivatives_are_those_of_the_position_and_continuous():
    t = np.linspace(0.0, PATH.t_end + 0.2, 4001)
    r, rd, rdd = PATH.evaluate(t)
    eps = 1e-6
    np.testing.assert_allclose(rd, (PATH.evaluate(t + eps)[0] - PATH.evaluate(t - eps)[0]) / (2 * eps), atol=1e-6)
    eps = 1e-8  # at a corner the acceleration grows like the jerk (12,000 m/s^3 here) times the distance in time
    np.testing.assert_allclose(rdd, (PATH.evaluate(t + eps)[1] - PATH.evaluate(t - eps)[1]) / (2 * eps), atol=2e-4)
    # C^2 in time: between samples the acceleration moves by at most the largest jerk (60 L / T^3) times the step
    L, T = np.linalg.norm(np.diff(PATH.corners(), axis=0), axis=1), np.diff(PATH.segment_times())
    jump = np.linalg.norm(np.diff(rdd, axis=0), axis=1).max()
    assert 0.2 * (60 * L / T**3).max() * (t[1] - t[0]) < jump <= (60 * L / T**3).max() * (t[1] - t[0])


def test_every_segment_reaches_the_same_peak_acceleration():
    bounds = PATH.segment_times()
    peaks = []
    for k in range(6):
        t = PATH.t_start + np.linspace(bounds[k], bounds[k + 1], 2001)[1:-1]
        peaks.append(np.linalg.norm(PATH.evaluate(t)[2], axis=1).max())
    np.testing.assert_allclose(peaks, peaks[0], rtol=1e-4)
    L = np.linalg.norm(np.diff(PATH.corners(), axis=0), axis=1)
    T = np.diff(bounds)
    np.testing.assert_allclose(peaks, 10 / np.sqrt(3) * L / T**2, rtol=1e-4)  # min-jerk: 5.77 L / T^2


@pytest.mark.parametrize(
    "field, value",
    [("center", (0.0, 0.0)), ("lift", 0.0), ("width", -1.0), ("cycle_time", np.inf), ("cycles", 1.5), ("t_start", -1)],
)
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ParameterError) as err:
        make_path("pick_and_place", **{field: value})
    assert err.value.quantity == field


def test_quintic_and_sinusoid_paths_move_in_space():
    q = QuinticPath(start=(0.1, 0.0, 0.2), end=(0.3, 0.1, 0.4), t_start=0.0, t_end=2.0)
    r, rd, _ = q.evaluate(np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(r[1], [0.2, 0.05, 0.3])
    assert r.shape == (3, 3) and rd[1, 2] > 0
    s = SinusoidPath(center=(0.0, 0.0, 0.5), amplitude=(0.1, 0.0, 0.02), phase=(0.0, 0.0, 0.0))
    assert s.evaluate(0.3)[0].shape == (3,)
    with pytest.raises(ParameterError, match="3 finite numbers"):
        QuinticPath(start=(0.1, 0.0, 0.2), end=(0.3, 0.1))
