"""QP backends agree and check their solutions; the active-set WLS reaches the box optimum; redistributed may not."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reduction import ServoTask
from reduction.errors import ParameterError, QPError, StrategyError
from reduction.qp import (
    BoxQP,
    QPProblem,
    QPSolution,
    available_backends,
    make_backend,
    servo_qp,
    unavailable_backends,
)
from reduction.qp import backends as qp_backends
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
        B=B,
        u_star=u_star,
        u_trial=u_star,
        lower=lower,
        upper=upper,
        weights=rng.uniform(0.1, 10.0, l),
        priority=tuple(range(l)),
        u_prev=rng.uniform(lower, upper),
        held=np.zeros(l, bool),
        held_values=u_star,
        t=0.0,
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
    with pytest.raises(ParameterError, match=r"clarabel.*cvxpy.*osqp"):
        make_backend("gurobi")


# --- the reduction.qp package: random box QPs, availability, the solution check ---

_instances = {}


def backend(name, k):
    """One instance per backend and size (cvxpy compiles once per size)."""
    if (name, k) not in _instances:
        _instances[name, k] = make_backend(name)
    return _instances[name, k]


def random_box_qp(seed, k, p_scale, x_scale):
    """A random box QP (k variables) whose bounds bind on some entries.

    ``P = p_scale (A^T A + c I)`` with ``c`` 1-100 % of the mean eigenvalue of
    ``A^T A``; the unconstrained optimum is ``x_scale * N(0, 1)``.  Each entry's
    box contains it, or lies below or above it, or is one-sided and binds
    (the other bound infinite), or fixes the entry (``lb == ub``).

    Returns
    -------
    P : ndarray, shape (k, k)
    q, lb, ub : ndarray, shape (k,)
    """
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(k, k))
    G = A.T @ A
    P = p_scale * (G + rng.uniform(1e-2, 1.0) * np.trace(G) / k * np.eye(k))
    P = (P + P.T) / 2
    x_free = x_scale * rng.normal(size=k)
    q = -P @ x_free
    width = x_scale * rng.uniform(0.1, 1.0, k)
    kind = rng.integers(0, 6, k)
    shift = np.select([kind == 1, kind == 2], [-1.5 * width, 1.5 * width], 0.0)  # 1: box below, 2: above
    lb, ub = x_free + shift - width, x_free + shift + width
    lb = np.where(kind == 3, -np.inf, lb)  # 3: no lower bound, the upper binds
    ub = np.where(kind == 3, x_free - 0.5 * width, ub)
    ub = np.where(kind == 4, np.inf, ub)  # 4: no upper bound, the lower binds
    lb = np.where(kind == 4, x_free + 0.5 * width, lb)
    lb = np.where(kind == 5, x_free + width, lb)  # 5: fixed
    ub = np.where(kind == 5, lb, ub)
    return P, q, lb, ub


#: Backends that must solve every problem: the active sets (active-set, daqp) and polished ADMM
#: (osqp) end on the exact active set.  The interior-point ones (clarabel, cvxpy over Clarabel, tolerances 1e-10)
#: decline a few (QPError: almost solved, insufficient progress, infeasible with ``lb == ub``,
#: residual just above 1e-6): 0.1-2 % of these problems, measured over 6,000.
ALWAYS = ("active-set", "daqp", "osqp")
#: Largest share of the problems of :func:`test_interior_point_backends_seldom_decline` declined.
MAX_DECLINED = 0.05
SCALES = dict(p_scale=st.sampled_from([1.0, 1e2, 1e4, 1e6]), x_scale=st.sampled_from([1e-2, 0.1, 1.0, 10.0]))


def solve_or_decline(P, q, lb, ub, k):
    """``{name: QPSolution or QPError}`` of every available backend."""
    out = {}
    for name in BACKENDS:
        try:
            out[name] = backend(name, k)(P, q, lb, ub)
        except QPError as exc:
            out[name] = exc
    return out


def test_every_backend_is_available():
    assert set(available_backends()) == {"active-set", "osqp", "clarabel", "cvxpy", "daqp"}, unavailable_backends()


@settings(max_examples=150, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 8), **SCALES)
def test_backends_agree_on_random_box_qps(seed, k, p_scale, x_scale):
    """Every solution returned is optimal, and all agree to 1e-6 of ``max(1, ||x||_inf)``.

    The interior-point backends stop within 1e-10 of the optimal gap, which
    leaves ``x`` up to about 1e-6 off near degenerate bounds (worst 9.4e-7 over
    6,000 random problems): the examples are derandomized so that the test is
    repeatable rather than flaky.
    """
    P, q, lb, ub = random_box_qp(seed, k, p_scale, x_scale)
    out = solve_or_decline(P, q, lb, ub, k)
    sols = {name: sol for name, sol in out.items() if isinstance(sol, QPSolution)}
    for name in ALWAYS:
        assert name in sols, (name, out[name])
    for name, sol in sols.items():
        assert sol.found and sol.is_optimal(), (name, sol.status, sol.failure())
        assert sol.problem.k == k and sol.x.shape == (k,)
    xs = np.array([s.x for s in sols.values()])
    scale = max(1.0, np.abs(xs).max())
    assert np.ptp(xs, axis=0).max() <= 1e-6 * scale, {n: s.x for n, s in sols.items()}


def test_interior_point_backends_seldom_decline():
    """Over 384 seeded problems of every scale, each backend declines at most 5 %, daqp and osqp none."""
    declined = dict.fromkeys(BACKENDS, 0)
    cases = [
        (seed, k, p, x)
        for seed in range(4)
        for k in range(1, 9)
        for p in (1.0, 1e2, 1e4, 1e6)
        for x in (1e-2, 1.0, 10.0)
    ]
    for seed, k, p, x in cases:
        for name, sol in solve_or_decline(*random_box_qp(seed, k, p, x), k).items():
            declined[name] += isinstance(sol, QPError)
    assert all(n <= MAX_DECLINED * len(cases) for n in declined.values()), declined
    assert all(declined[name] == 0 for name in ALWAYS), declined


def test_unknown_backend_lists_every_available_one():
    with pytest.raises(ParameterError) as info:
        make_backend("gurobi")
    for name in available_backends():
        assert repr(name) in str(info.value)


def test_backend_whose_library_does_not_import_is_unavailable_with_the_reason(monkeypatch):
    monkeypatch.setitem(qp_backends.BACKEND_MODULES, "nolib", ("nolib_backend", "NoLibBackend"))
    monkeypatch.setattr(qp_backends, "_reasons", {})
    assert "nolib" not in available_backends()
    assert "ModuleNotFoundError" in unavailable_backends()["nolib"]
    with pytest.raises(
        ParameterError,
        match=r"expected one of \['active-set', 'clarabel', 'cvxpy', 'daqp', 'osqp'\].*nolib unavailable",
    ):
        make_backend("nolib")


def _optimum(k=3):
    P, q, lb, ub = random_box_qp(7, k, 1.0, 1.0)
    return P, q, lb, ub, make_backend("daqp")(P, q, lb, ub).x


@pytest.mark.parametrize("name", sorted(BACKENDS))
@pytest.mark.parametrize(
    "wrong, reason",
    [
        (lambda x, lb, ub: np.clip(x + 0.05, lb, ub), "optimality residual"),  # moves the free entries
        (lambda x, lb, ub: np.where(np.isfinite(ub), ub + 1e-3, x), "violates a bound"),
        (lambda x, lb, ub: np.full_like(x, np.nan), "not a finite array"),
    ],
    ids=["not-optimal", "out-of-bounds", "nan"],
)
def test_a_wrong_solution_is_caught(monkeypatch, name, wrong, reason):
    """A backend whose library reports success with a wrong point raises QPError."""
    P, q, lb, ub, x_opt = _optimum()
    cls = type(make_backend(name))
    solve = cls.solve

    def wrong_solve(self, problem):
        x, code = solve(self, problem)
        return wrong(np.asarray(x, dtype=float), problem.lb, problem.ub), code

    monkeypatch.setattr(cls, "solve", wrong_solve)
    with pytest.raises(QPError, match=reason) as info:
        make_backend(name)(P, q, lb, ub)
    err = info.value
    assert isinstance(err, StrategyError) and err.backend == name
    np.testing.assert_array_equal(err.problem.P, P)
    np.testing.assert_array_equal(err.problem.lb, lb)
    assert err.solution.found and err.reason.startswith(f"status {err.solution.status}, but")


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_a_failed_status_is_caught_through_the_table(monkeypatch, name):
    P, q, lb, ub, _ = _optimum()
    cls = type(make_backend(name))
    failed = next(code for code, (ok, _) in cls.STATUS.items() if not ok)
    monkeypatch.setattr(cls, "solve", lambda self, problem: (np.zeros(problem.k), failed))
    with pytest.raises(QPError, match=rf"^QP backend {name}: status {re.escape(cls.STATUS[failed][1])}$"):
        make_backend(name)(P, q, lb, ub)
    monkeypatch.setattr(cls, "solve", lambda self, problem: (np.zeros(problem.k), "no such code"))
    with pytest.raises(QPError, match="unknown status 'no such code'"):
        make_backend(name)(P, q, lb, ub)


def test_box_qp_strategy_turns_a_wrong_solution_into_its_failure(monkeypatch):
    cls = type(make_backend("osqp"))
    monkeypatch.setattr(cls, "solve", lambda self, problem: (problem.ub + 1.0, 1))
    task = random_task(3, 2)
    with pytest.raises(
        StrategyError,
        match=r"strategy 'qp' raised StrategyError: QP backend osqp failed: "
        r"status solved, but x violates a bound",
    ):
        BoxQP(backend="osqp")(task)


def test_residuals_at_and_off_the_optimum():
    P, q, lb, ub, x = _optimum(4)
    sol = QPSolution(x, True, "optimal", QPProblem.of(P, q, lb, ub))
    assert sol.primal_residual(lb, ub) == 0.0 and sol.dual_residual(P, q, lb, ub) < 1e-12
    assert sol.is_optimal(1e-12)
    off = QPSolution(np.clip(x + 0.1, lb, ub), True, "optimal", sol.problem)
    assert off.dual_residual(P, q, lb, ub) > 1e-3 and not off.is_optimal()
    # the residual does not depend on the scale of the objective
    assert np.isclose(off.dual_residual(1e6 * P, 1e6 * q, lb, ub), off.dual_residual(P, q, lb, ub))
    with pytest.raises(ValueError, match="carries no problem"):
        QPSolution(x, True, "optimal").is_optimal()
