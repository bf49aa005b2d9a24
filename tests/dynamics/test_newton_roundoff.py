"""The CTC step's constraint rows ``phi / h^2`` converge at round-off (:func:`dynamics.ctc.constraint_tolerance`).

A small step on a system whose coordinates are large (the Delta robot's
work plane 0.9 m below its base) puts the round-off of ``phi / h^2`` above
TOL = 1e-9: Newton stalled there, 1.3e-9 for 24 iterations, and the run
ended ``newton_failed``.  The floor lets such a step converge, and leaves
TOL in force where the floor is below it (the seed's 2 ms on its arm).
"""

import numpy as np
import pytest

from dynamics import PickAndPlacePath
from dynamics.ctc import CTCStep, constraint_tolerance
from dynamics.systems import assemble, get_system
from dynamics.tolerances import TOL
from reduction import simulate
from reduction.loop.setup import RunSetup
from reduction.registry import get_strategy


def _delta(h):
    entry = get_system("delta")
    model = entry.build()
    servo = entry.servo(model, PickAndPlacePath(center=(0.0, 0.0, -0.9), cycle_time=0.5, t_start=0.01))
    q0 = assemble(model, servo, entry.guess, np.array([0.001, -0.001, 0.002]))
    return model, servo, q0


def test_the_floor_is_tol_on_the_seed_arm_and_above_it_for_a_small_step_on_the_delta():
    seed_q0 = np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588])
    assert constraint_tolerance(TOL, seed_q0, 0.002) == TOL
    _, _, q0 = _delta(0.00025)
    floor = constraint_tolerance(TOL, q0, 0.00025)
    assert 1e-8 < floor < 1e-7  # 8 eps (1 + 0.9^2) / h^2; still a position residual of 2e-15 m
    assert floor * 0.00025**2 < 1e-14


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_quarter_millisecond_step_on_the_delta_converges(engine):
    model, servo, q0 = _delta(0.00025)
    res = simulate(
        RunSetup(model, servo, q0, h=0.00025, duration=0.05, P=25.0, D=10.0), get_strategy("none")(), engine=engine
    )
    assert res.status == "ok", res.message
    assert np.abs(res.servo_error).max() < 3e-3


def test_a_step_stalled_at_round_off_counts_as_converged_and_the_rows_still_hold():
    model, servo, q0 = _delta(0.00025)
    h = 0.00025
    step = CTCStep(model, servo, P=25.0, D=10.0, h=h)
    r = step.solve(q0, np.zeros(model.n), h)
    assert r.converged and r.iterations <= 3
    R, _ = step.residual_jacobian(q0, np.zeros(model.n), h, r.y, r.lam, r.u)
    n, m = model.n, model.m
    assert np.abs(R[:n]).max() <= TOL and np.abs(R[n + m :]).max() <= TOL  # dynamics and servo rows: TOL
    assert np.abs(model.constraints(r.q)).max() < 1e-14  # the constraints at round-off (m^2)
