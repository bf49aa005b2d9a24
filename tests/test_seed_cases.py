"""The paper's claims for cases A, B, C (SEED_CASES.md, "What the paper reports")."""

import numpy as np

LIMIT = 0.04  # N m


def _saturated(res, j=0):
    """Mask of the samples whose torque j is applied at the limit."""
    return np.abs(res.u[:, j]) >= LIMIT * (1 - 1e-9)


def test_all_cases_complete(seed_results):
    for label, res in seed_results.items():
        assert res.status == "ok", (label, res.message)
        assert res.t[-1] == 10.0 and res.t.size == 5001


def test_initial_errors_are_those_of_the_seed(seed_results):
    for res in seed_results.values():
        np.testing.assert_allclose(res.servo_error[0], [0.004, 0.012], atol=1e-8)


def test_case_A_torques_reach_about_0_08(seed_results):
    peak = np.nanmax(np.abs(seed_results["A"].u))
    assert 0.065 < peak < 0.095


def test_case_A_errors_vanish_quickly_then_stay_under_0_2_mm(seed_results):
    res = seed_results["A"]
    s = np.abs(res.servo_error)
    # from some time under 2 s on, the violation stays under 0.2 mm to the end
    above = np.nonzero(np.any(s >= 2e-4, axis=1))[0]
    settle = res.t[above[-1] + 1]
    assert settle < 2.0
    assert s[res.t >= settle].max() < 2e-4
    # the initial errors decay like a critically damped P=25, D=10 loop: < 1 mm at 1 s
    assert s[res.t >= 1.0].max() < 1e-3


def test_case_B_T1_saturates_and_errors_grow(seed_results):
    A, B = seed_results["A"], seed_results["B"]
    sat = _saturated(B, 0)
    assert sat.sum() > 100  # T1 at the limit for > 0.2 s
    assert np.nanmax(np.abs(B.u_cmd[:, 0])) > LIMIT  # the controller asked for more
    late = A.t >= 2.0
    err_A = np.abs(A.servo_error[late]).max()
    err_B = np.abs(B.servo_error[late]).max()
    assert err_B > 20 * err_A  # "significant increment" of the servo errors
    # the growth happens while T1 is saturated
    k_peak = np.argmax(np.abs(B.servo_error[:, 0]) * late)
    window = sat[max(k_peak - 500, 0) : k_peak + 1]
    assert window.any()


def test_case_B_T2_stays_under_its_limit(seed_results):
    assert np.nanmax(np.abs(seed_results["B"].u_cmd[:, 1])) < LIMIT


def test_case_C_recomputes_T2_larger_than_B_while_T1_saturated(seed_results):
    B, C = seed_results["B"], seed_results["C"]
    sat = _saturated(C, 0)
    assert C.held[:, 0].sum() > 100  # the strategy held T1 at its limit
    assert np.nanmax(np.abs(C.u[sat, 1])) > 1.3 * np.nanmax(np.abs(B.u[_saturated(B, 0), 1]))
    # nothing is left to the actuator: the controller's own torques respect the bound,
    # and a held torque sits exactly at it
    assert np.nanmax(np.abs(C.u_cmd)) <= LIMIT + 1e-9
    np.testing.assert_array_equal(np.abs(C.u_cmd[C.held[:, 0], 0]), LIMIT)


def test_case_C_s1_far_smaller_than_in_B(seed_results):
    B, C = seed_results["B"], seed_results["C"]
    late = B.t >= 2.0
    assert np.abs(C.servo_error[late, 0]).max() < 0.1 * np.abs(B.servo_error[late, 0]).max()
