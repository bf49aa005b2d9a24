"""The strategy contract beyond one step: what a task carries, every_step, reset, info, the preview."""

import numpy as np
from strategy_cases import seed_run

from reduction import Reduction, ReductionStrategy, simulate
from reduction.loop.preview import nominal_preview


class Recorder(ReductionStrategy):
    """Keeps every task it sees; returns the classical step (so the run is case A's)."""

    name = "recorder"
    every_step = True
    needs_preview = True

    def __init__(self, **params):
        super().__init__(**params)
        self.tasks, self.resets = [], []

    def reset(self, run):
        self.resets.append(run)
        self.tasks.clear()

    def reduce(self, task):
        self.tasks.append(task)
        return Reduction(np.zeros(task.l, bool), np.zeros(task.l), np.eye(task.l), {"seen": 1.0, "t": task.t})


def test_every_step_strategy_sees_each_step_with_its_measured_error_and_commanded_acceleration():
    kw = seed_run("A", duration=0.2)
    rec = Recorder()
    res = simulate(kw, strategy=rec)
    ref = simulate(kw, engine="python")  # the plugin runs the Python loop: compared to the bit
    np.testing.assert_array_equal(res.u_cmd, ref.u_cmd)  # keep_all leaves u* exactly
    assert len(rec.resets) == 1 and rec.resets[0].n_steps == 100 and rec.resets[0].h == kw.h
    assert [t.step for t in rec.tasks] == list(range(100))
    h = kw.h
    for k in (0, 1, 50):
        task = rec.tasks[k]
        assert task.h == h and task.P == kw.P and task.D == kw.D
        assert task.kappa == 1 + h * kw.D + h * h * kw.P
        np.testing.assert_allclose(task.e0, res.servo_error[k], atol=1e-15)  # positions are measured exactly
        if k:  # backward-difference velocity: the rate of the error over the last step, plus c
            np.testing.assert_allclose(task.edot0, (res.servo_error[k] - res.servo_error[k - 1]) / h, atol=2e-3)
        # eq. 7 holds at u*: alpha_des = -(D (G y + c) + P phi_s) + what the path asks
        assert task.alpha_des.shape == (2,) and np.all(np.isfinite(task.alpha_des))
    assert rec.tasks[0].preview is not None and rec.tasks[0].preview.u_ref.shape == (100, 2)
    assert res.strategy_info["seen"] == {"sum": 100.0, "max": 1.0}
    assert res.strategy_info["t"]["max"] == res.t[-1]


def test_commanded_acceleration_is_the_servo_acceleration_of_the_unconstrained_step():
    """alpha_des = -(G_q' y + c' + D (G_q y + c) + P phi_s) is the task acceleration G_q qdd of the step.

    In case A the plant follows the controller's backward-Euler step, so the
    second difference of ``G q`` of the plant matches it to O(h): 1.5 % here.
    """
    kw = seed_run("A", duration=0.6)
    rec = Recorder()
    res = simulate(kw, strategy=rec)
    h, G = kw.h, kw.servo.G
    for k in (50, 200):
        achieved = G @ (res.q[k + 1] - 2 * res.q[k] + res.q[k - 1]) / h**2
        np.testing.assert_allclose(achieved, rec.tasks[k].alpha_des, rtol=0.03, atol=1e-4)


def test_preview_is_the_unconstrained_torque_along_the_reference():
    kw = seed_run("A", duration=10.0)
    preview = nominal_preview(kw)
    res = simulate(kw)
    late = res.t[:-1] >= 2.0  # case A tracks the reference within 0.2 mm after the transient
    np.testing.assert_allclose(preview.u_ref[late], res.u_cmd[:-1][late], atol=2e-3)
    assert np.abs(preview.u_ref).max() > 0.07  # the nominal needs 0.076 N m at the steep part
    u, B = preview.window(4998, 5)
    assert u.shape == (5, 2) and B.shape == (5, 2, 2)
    np.testing.assert_array_equal(u[-1], preview.u_ref[-1])  # held past the end


def test_a_per_step_strategy_is_not_called_inside_the_box():
    class Counting(Recorder):
        every_step = False
        needs_preview = False

    rec = Counting()
    res = simulate(seed_run("A", duration=1.0), strategy=rec)
    assert res.status == "ok" and rec.tasks == [] and res.strategy_info == {}
