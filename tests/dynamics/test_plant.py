"""The plant (RK4 + projection): order of accuracy, constraint drift, error over the seed case."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dynamics

#: Constant torque (N m) of the convergence test and its duration (s).
TORQUE = np.array([0.03, -0.02])
DURATION = 1.0
STEPS = (0.02, 0.01, 0.005)


@pytest.fixture(scope="module")
def free_motion(seed):
    """Seed arm, a consistent moving initial state and a DOP853 reference end state.

    The reference integrates the index-1 ODE ``q' = y, y' = qdd(q, y, u)`` with
    tight tolerances and no projection: it shares only the model's
    accelerations (checked against joint angles elsewhere) with the plant.
    """
    model = seed.model
    q0, y0 = dynamics.project(model, seed.q0, np.array([0.0, 0.0, 0.3, -0.2, 0.5, 0.4]))

    def rhs(_, z):
        return np.concatenate([z[6:], model.accelerations(z[:6], z[6:], TORQUE)[0]])

    ref = solve_ivp(rhs, (0.0, DURATION), np.concatenate([q0, y0]), method="DOP853", rtol=1e-13, atol=1e-13)
    assert ref.success, ref.message
    q_ref = ref.y[:6, -1]
    assert np.max(np.abs(model.constraints(q_ref))) < 1e-12
    return model, q0, y0, q_ref


def integrate(plant, q, y, u, dt, duration):
    """Hold ``u`` over ``duration`` (s) in plant steps of ``dt`` (s); end state."""
    for _ in range(int(round(duration / dt))):
        q, y = plant.step(q, y, u, dt)
    return q, y


def test_plant_global_error_is_fourth_order(free_motion):
    model, q0, y0, q_ref = free_motion
    plant = dynamics.Plant(model)
    errors = np.array([np.max(np.abs(integrate(plant, q0, y0, TORQUE, dt, DURATION)[0] - q_ref)) for dt in STEPS])
    orders = np.log2(errors[:-1] / errors[1:])
    assert np.all((orders > 3.5) & (orders < 4.5)), f"errors {errors}, observed orders {orders}"
    assert errors[0] < 1e-5  # and the constant is sane: under 10 um at dt = 20 ms


def test_substeps_divide_the_step(free_motion):
    """``Plant(substeps=k).step(dt)`` is ``k`` plant steps of ``dt / k``."""
    model, q0, y0, _ = free_motion
    q_a, y_a = dynamics.Plant(model, substeps=4).step(q0, y0, TORQUE, 0.02)
    q_b, y_b = integrate(dynamics.Plant(model), q0, y0, TORQUE, 0.005, 0.02)
    np.testing.assert_allclose(q_a, q_b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(y_a, y_b, rtol=0, atol=1e-14)


def test_constraint_drift_stays_at_round_off_over_the_seed_run(seed_run_a, seed):
    model = seed.model
    phi = np.array([model.constraints(q) for q in seed_run_a.q])
    velocity = np.array([model.constraint_jacobian(q) @ y for q, y in zip(seed_run_a.q, seed_run_a.y)])
    assert seed_run_a.t.size == 5001
    assert np.max(np.abs(phi)) < 1e-12, (
        f"max |phi| = {np.max(np.abs(phi)):.3g} at sample {np.argmax(np.max(np.abs(phi), axis=1))}"
    )
    assert np.max(np.abs(velocity)) < 1e-12, f"max |Phi_q y| = {np.max(np.abs(velocity)):.3g}"


def test_plant_error_over_the_seed_case_is_negligible(seed_run_a, seed):
    """Four RK4 substeps per controller step change the end point by far less than 1 um."""
    fine = seed.run(plant_substeps=4)
    assert fine.status == "ok", fine.message
    end_coarse = seed.model.point(seed_run_a.q, "end")
    end_fine = seed.model.point(fine.q, "end")
    difference = np.max(np.abs(end_coarse - end_fine))
    assert difference < 1e-7, f"end point differs by {difference:.3g} m"
    # the same controller ran, so the torques agree closely too (N m)
    assert np.nanmax(np.abs(seed_run_a.u - fine.u)) < 1e-8
