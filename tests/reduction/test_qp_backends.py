"""QP backends agree; the active-set WLS reaches the box optimum; redistributed may not."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reduction import ServoTask
from reduction.qp import available_backends, make_backend, servo_qp
from reduction.errors import SpecError
from reduction.wls import WeightedLeastSquares

BACKENDS = available_backends()


def random_task(seed, l):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(l, l)))
    B = Q @ np.diag(rng.uniform(0.3, 3.0, l)) @ np.linalg.qr(rng.normal(size=(l, l)))[0]
    B *= rng.uniform(1.0, 100.0)  # (m/s^2) per N m, as in the arm
    upper = rng.uniform(0.02, 0.1, l)
    lower = -upper * rng.uniform(0.5, 1.5, l)
    u_star = rng.uniform(-3, 3, l) * upper
    return ServoTask(
        B=B, u_star=u_star, u_trial=u_star, lower=lower, upper=upper,
        weights=rng.uniform(0.1, 10.0, l), priority=tuple(range(l)), u_prev=rng.uniform(lower, upper),
        held=np.zeros(l, bool), held_values=u_star, t=0.0,
    )


def solve_all(task, rho):
    P, q = servo_qp(task, rho)
    return {name: make_backend(name)(P, q, task.lower, task.upper) for name in BACKENDS}


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), l=st.integers(1, 4), rho=st.sampled_from([0.0, 1e-6, 1e-2]))
def test_backends_agree_to_1e_6(seed, l, rho):
    task = random_task(seed, l)
    sols = solve_all(task, rho)
    for name, sol in sols.items():
        assert sol.found, (name, sol.status)
        assert sol.primal_residual(task.lower, task.upper) < 1e-8
    xs = np.array([s.x for s in sols.values()])
    assert np.ptp(xs, axis=0).max() < 1e-6, {n: s.x for n, s in sols.items()}


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), l=st.integers(1, 4))
def test_active_set_wls_is_the_box_optimum(seed, l):
    """Without regularization the QP and the active-set WLS solve the same problem."""
    task = random_task(seed, l)
    P, q = servo_qp(task, 0.0)
    x_qp = make_backend("clarabel")(P, q, task.lower, task.upper).x
    held, u = WeightedLeastSquares._active_set(task)
    assert np.all(u <= task.upper + 1e-12) and np.all(u >= task.lower - 1e-12)
    np.testing.assert_allclose(u, x_qp, atol=1e-6)
    assert task.cost(u) <= task.cost(x_qp) * (1 + 1e-9) + 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), l=st.integers(1, 4))
def test_redistributed_is_feasible_and_never_better_than_active_set(seed, l):
    task = random_task(seed, l)
    held_r, values_r = WeightedLeastSquares._redistributed(task)
    u_r = task.predicted(held_r, values_r)
    assert np.all(u_r <= task.upper + 1e-9) and np.all(u_r >= task.lower - 1e-9)
    _, u_a = WeightedLeastSquares._active_set(task)
    assert task.cost(u_a) <= task.cost(u_r) * (1 + 1e-9) + 1e-12


def test_active_set_releases_where_redistribution_cannot():
    """Over seeded random 3-input tasks the active set is strictly better on some."""
    better = 0
    for seed in range(200):
        task = random_task(seed, 3)
        held_r, values_r = WeightedLeastSquares._redistributed(task)
        _, u_a = WeightedLeastSquares._active_set(task)
        better += task.cost(u_a) < 0.999 * task.cost(task.predicted(held_r, values_r))
    assert better >= 5


def test_unknown_backend_lists_the_available():
    with pytest.raises(SpecError, match=r"clarabel.*cvxpy.*osqp"):
        make_backend("gurobi")
