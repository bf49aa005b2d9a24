"""``sns``: hand-computed scalings, the direction of the task acceleration, row dropping.

No per-step optimality is promised (or tested): keeping the direction costs
servo error next to ``qp``, the per-step optimum.
"""

import numpy as np
import pytest
from bundled import run_setup
from scipy.optimize import linprog
from strategy_cases import hand_task, linear_step, seed_run

import dynamics
from dynamics import CTCStep, Measurement
from dynamics.systems import SYSTEMS, assemble
from reduction import Controller, RunSetup, simulate
from reduction.loop.controller import outside_bounds
from reduction.qp import BoxQP
from reduction.registry import make_strategy
from reduction.rowdrop import RowDrop
from reduction.sns import TaskScaling, orthogonal_rows, task_scaling

KAPPA_RUN = dict(h=0.1, P=10.0, D=5.0)  # kappa = 1 + 0.5 + 0.1 = 1.6


def test_2x2_known_answer():
    """B = [[2, 1], [0, 1]], alpha = (0.5, 0.5), kappa = 1.6, u* = (0.3, 1), |u| <= 0.5.

    kappa B^{-1} alpha = 1.6 (0, 0.5) = (0, 0.8), so u_z = (0.3, 0.2) and
    u(s) = (0.3, 0.2 + 0.8 s): T2 reaches 0.5 at s = 0.375.  T2 is held
    there; S = [-1, 1] / sqrt 2.  The achieved task acceleration
    alpha + B du / kappa = (0.5, 0.5) - (0.5, 0.5) / 1.6 = 0.375 alpha.
    """
    alpha = np.array([0.5, 0.5])
    task = hand_task([[2, 1], [0, 1]], [0.3, 1.0], 0.5, alpha_des=alpha, **KAPPA_RUN)
    assert task.kappa == pytest.approx(1.6)
    red = TaskScaling()(task)
    assert red.info["fallback"] == 0 and red.info["scale"] == pytest.approx(0.375)
    np.testing.assert_array_equal(red.held, [False, True])
    assert red.values[1] == 0.5
    np.testing.assert_allclose(red.S, [[-(2**-0.5), 2**-0.5]])
    u = linear_step(task, red)
    np.testing.assert_allclose(u, [0.3, 0.5], atol=1e-12)
    np.testing.assert_allclose(alpha + task.B @ (u - task.u_star) / task.kappa, 0.375 * alpha, atol=1e-12)


def test_3x3_known_answer():
    """B = I, kappa = 1, alpha = u* = (1, 2, 3), |u| <= 1.5: u_z = 0, u(s) = s alpha, s = 0.5 (T3)."""
    alpha = np.array([1.0, 2.0, 3.0])
    task = hand_task(np.eye(3), alpha, 1.5, alpha_des=alpha)
    red = TaskScaling()(task)
    assert red.info["scale"] == pytest.approx(0.5)
    np.testing.assert_array_equal(red.held, [False, False, True])
    assert red.values[2] == 1.5
    assert red.S.shape == (2, 3)
    np.testing.assert_allclose(red.S @ alpha, 0.0, atol=1e-12)
    np.testing.assert_allclose(red.S @ red.S.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(linear_step(task, red), [0.5, 1.0, 1.5], atol=1e-12)


def test_alpha_along_a_servo_row_is_row_dropping_of_the_other_row():
    """alpha = (1, 0): S = [0, 1] keeps row 1, and T1 (the saturated input) is the critical one.

    B = [[2, 1], [1, 3]], B^{-1} alpha = (0.6, -0.2), u* = (1, 0.1): u_z =
    (0.4, 0.3), T1 reaches 0.5 at s = 1/6.
    """
    task = hand_task([[2, 1], [1, 3]], [1.0, 0.1], 0.5, alpha_des=np.array([1.0, 0.0]))
    red = TaskScaling()(task)
    assert red.info["scale"] == pytest.approx(1 / 6)
    assert red.same_as(RowDrop(mode="priority", priority=[1, 0])(task))


@pytest.mark.parametrize(
    "over, reason",
    [
        (dict(bound=0.25), "u_z outside the box"),
        (dict(alpha_des=None), "no alpha_des"),
        (dict(round=1), "later round"),
    ],
)
def test_fallback_is_the_box_qp(over, reason):
    over = {"alpha_des": np.array([0.5, 0.5]), **KAPPA_RUN, **over}
    bound = over.pop("bound", 0.5)
    task = hand_task([[2, 1], [0, 1]], [0.3, 1.0], bound, **over)
    red = TaskScaling()(task)
    assert red.info["fallback"] == 1 and red.info["fallback_reason"] == reason
    assert red.same_as(BoxQP()(task))


def test_fallback_when_s_b_free_is_ill_conditioned():
    alpha = np.array([1.0, 2.0, 3.0])
    task = hand_task(np.diag([1.0, 1.0, 1.0]), alpha, 1.5, alpha_des=alpha)
    assert TaskScaling(max_condition=1e8)(task).info["fallback"] == 0
    red = TaskScaling(max_condition=1.0)(task)  # cond(S B_F) > 1 here
    assert red.info["fallback_reason"] == "ill-conditioned S B_F"


def test_orthogonal_rows():
    np.testing.assert_array_equal(orthogonal_rows([3.0, 4.0]), [[-0.8, 0.6]])
    assert orthogonal_rows([2.0]).shape == (0, 1)


def random_redundant(rng):
    k = int(rng.integers(1, 4))
    p = k + int(rng.integers(1, 4))
    J = rng.normal(size=(k, p))
    ub, lb = rng.uniform(0.5, 1.5, p), -rng.uniform(0.5, 1.5, p)
    u_z = rng.uniform(0.9 * lb, 0.9 * ub)
    xd = rng.normal(size=k) * rng.uniform(1, 10)
    return J, xd, J @ u_z, lb, ub


def lp_scale(J, xd, c, lb, ub):
    p = J.shape[1]
    res = linprog(
        np.r_[np.zeros(p), -1.0], A_eq=np.hstack([J, -xd[:, None]]), b_eq=c, bounds=list(zip(lb, ub)) + [(0, 1)]
    )
    return -res.fun


def test_opt_sns_reaches_the_largest_scale_on_redundant_tasks():
    """More inputs than task rows: the SNS loop with the multiplier tests gives the LP's max s."""
    rng = np.random.default_rng(7)
    plain_short = 0
    for _ in range(400):
        J, xd, c, lb, ub = random_redundant(rng)
        none = np.zeros(J.shape[1], bool)
        s_max = lp_scale(J, xd, c, lb, ub)
        for optimal in (True, False):
            sc = task_scaling(J, xd, c, lb, ub, none, np.zeros(J.shape[1]), optimal=optimal)
            assert np.all(sc.u <= ub + 1e-9) and np.all(sc.u >= lb - 1e-9)
            np.testing.assert_allclose(J @ sc.u, sc.s * xd + c, atol=1e-8)
            if optimal:
                assert sc.s == pytest.approx(s_max, abs=1e-8)
            else:
                plain_short += sc.s < s_max - 1e-8
    assert plain_short > 0  # the multiplier tests are needed


# -- closed loop -----------------------------------------------------------------


class Recording(TaskScaling):
    """``sns`` keeping the info of its latest answer."""

    def reduce(self, task):
        red = super().reduce(task)
        self.last = red.info
        return red


def system_run(system, limits):
    """The seed's case C, or the first run of the five-bar study, at ``limits``, 7 s."""
    if system == "five_bar":
        return run_setup("five_bar", limits=limits, duration=7.0)
    kw = seed_run("C", limits=limits, duration=7.0)
    model = SYSTEMS[system].build()
    return kw.replace(model=model, servo=SYSTEMS[system].servo(model, kw.servo.path))


@pytest.mark.parametrize("system, limits", [("two_link_rotated", 0.04), ("two_link", 0.02), ("five_bar", 0.015)])
def test_achieved_task_acceleration_is_parallel_to_the_commanded_one(system, limits):
    kw = system_run(system, limits)
    ref = simulate(kw, strategy=make_strategy("sns"))
    assert ref.status == "ok"
    model, servo, h = kw.model, kw.servo, kw.h
    ctc = CTCStep(model, servo, kw.P, kw.D, h)
    lower, upper = ref.lower, ref.upper
    strategy = Recording()
    controller = Controller(ctc, lower, upper, strategy, priority=kw.priority)
    meas = Measurement("backward_difference")
    saturated = kept = 0
    for k in range(ref.t.size - 1):
        q0, y0 = meas.read(ref.q[k], ref.y[k], h, first=k == 0)
        t = ref.t[k + 1]
        full = ctc.solve(q0, y0, t)
        if not outside_bounds(full.u, lower, upper):
            continue
        saturated += 1
        controller.guess = (full.y, full.lam, full.u)
        out = controller(q0, y0, t)
        assert out.ok
        if strategy.last["fallback"]:
            continue
        kept += 1
        step = ctc.solve(q0, y0, t, controller.guess, np.ones(model.l, bool), out.u, np.zeros((0, model.l)))
        G = servo.jacobian(step.q, t)
        a, alpha = G @ (step.y - y0) / h, G @ (full.y - y0) / h
        assert a @ alpha / (np.linalg.norm(a) * np.linalg.norm(alpha)) > 1 - 1e-6, t
    assert saturated > 100 and kept > 0.9 * saturated


def rotation(deg):
    th = np.deg2rad(deg)
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


@pytest.fixture(scope="module")
def seed_arm_runs():
    """Case C at 0.04 N m: servo rows along x and y, and rotated by 45 degrees."""
    path = dynamics.make_path("arctan", width=0.4, speed=3.0, t_center=5.0, x_center=0.0, y=-0.6)
    q0 = np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588])
    run = dict(h=0.002, duration=10, P=25, D=10, limits=0.04, priority=[0, 1])
    out = {}
    for system in ("two_link", "two_link_rotated"):
        model = SYSTEMS[system].build()
        servo = SYSTEMS[system].servo(model, path)
        for name, params in [("sns", {}), ("row-drop", {}), ("row-drop", {"mode": "priority", "priority": [1, 0]})]:
            res = simulate(RunSetup(model, servo, q0, **run), strategy=make_strategy(name, **params))
            assert res.status == "ok"
            R = rotation(45.0 if system.endswith("rotated") else 0.0)
            out[system, name, params.get("mode", "best")] = res, res.servo_error @ R.T  # errors along x, y
    return out


def test_oblique_task_sns_and_row_dropping_differ(seed_arm_runs):
    (sns, e_sns), (rd, e_rd) = (
        seed_arm_runs["two_link_rotated", "sns", "best"],
        seed_arm_runs["two_link_rotated", "row-drop", "best"],
    )
    assert np.abs(e_sns - e_rd).max() > 5e-3  # m
    assert np.nanmax(np.abs(sns.u_cmd - rd.u_cmd)) > 5e-3  # N m


def test_sns_does_not_depend_on_the_servo_rows_frame(seed_arm_runs):
    (_, e0), (_, e45) = seed_arm_runs["two_link", "sns", "best"], seed_arm_runs["two_link_rotated", "sns", "best"]
    assert np.abs(e0 - e45).max() < 1e-9


def test_commanded_acceleration_along_x_sns_is_row_dropping_of_y(seed_arm_runs):
    """Unrotated rows: alpha_des is along x up to the plant's discretization mismatch (~1e-5)."""
    (sns, e_sns) = seed_arm_runs["two_link", "sns", "best"]
    for mode in ("best", "priority"):
        rd, e_rd = seed_arm_runs["two_link", "row-drop", mode]
        assert np.abs(e_sns - e_rd).max() < 1e-5
        np.testing.assert_array_equal(sns.held, rd.held)


def test_step_with_alpha_exactly_along_x_is_row_dropping_of_y():
    """A saturated state with zero y error and rate: alpha_y = 0 (to Newton's tolerance).

    sns and row-drop keeping the y row then give the same torques to 1e-9 N m.
    """
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=3.0, t_center=5.0, x_center=0.0, y=-0.6)
    servo = dynamics.PointTracking(model.n, model.point_names.index("end"), path)
    h, t0 = 0.002, 4.8
    q0 = assemble(model, servo, SYSTEMS["two_link"].guess, [0.002, 0.0], t=t0)
    _, rd, _ = path.evaluate(t0)
    J = np.vstack([model.constraint_jacobian(q0), servo.jacobian(q0, t0)])
    y0 = np.linalg.solve(J, np.r_[np.zeros(model.m), rd + [0.01, 0.0]])  # end-point velocity (x_d' + 0.01, 0)
    ctc = CTCStep(model, servo, 25.0, 10.0, h)
    lower, upper = -np.full(2, 0.04), np.full(2, 0.04)
    full = ctc.solve(q0, y0, t0 + h)
    alpha = servo.jacobian(full.q, t0 + h) @ (full.y - y0) / h
    assert abs(alpha[1]) < 1e-8 * abs(alpha[0]) and outside_bounds(full.u, lower, upper)
    u = {}
    for name, s in [("sns", TaskScaling()), ("row-drop", RowDrop(mode="priority", priority=[1, 0]))]:
        out = Controller(ctc, lower, upper, s)(q0, y0, t0 + h)
        assert out.ok and out.held.sum() == 1
        u[name] = out.u
    np.testing.assert_allclose(u["sns"], u["row-drop"], rtol=0, atol=1e-9)
