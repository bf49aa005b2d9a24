"""``mpc`` in the compiled loop against the Python one, its reference (reduction/loop/compiled/mpc.py).

Three nets: the kernel's box QP against its NumPy reference and enumeration
(:func:`reduction.mpc_model.box_qp_active_set`); ``mpc``'s kernel task by task
on the tasks of a Python run, plan carried over, against ``MPC.reduce``; and
whole runs of both engines on the seed arm, five_bar and three_link in each
mode the kernel covers.  Where a parameter is not covered, ``auto`` runs
Python and ``compiled`` refuses, naming it.
"""

import itertools

import numpy as np
import pytest
from test_engines import study_setup

from dynamics.actuator import Actuator
from dynamics.errors import ParameterError
from reduction import simulate
from reduction.loop.choice import choose
from reduction.loop.compiled.mpc_qp import box_qp_active_set as kernel_qp
from reduction.loop.engine import mpc_kernel_reduce
from reduction.mpc import MPC
from reduction.mpc_model import box_qp_active_set
from reduction.registry import make_strategy

#: Trajectories (m, m/s); torques (N m): per step the two engines' plans agree to ~1e-12, which the
#: closed loop (the backward-difference velocity, 1/h) carries to ~2e-9 in the torques over a run.
TOL, TOL_U = 1e-9, 1e-8


def random_qp(rng, k, cond=1e3):
    Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    P = Q @ np.diag(np.geomspace(1.0, cond, k)) @ Q.T
    return 0.5 * (P + P.T), 3 * rng.standard_normal(k), -np.ones(k), np.ones(k)


def enumerated(P, q, lb, ub):
    """The box optimum by trying every lower/free/upper pattern."""
    best, arg = np.inf, None
    for sides in itertools.product((-1, 0, 1), repeat=q.size):
        sides = np.array(sides)
        x = np.where(sides > 0, ub, np.where(sides < 0, lb, 0.0))
        f = sides == 0
        if f.any():
            x[f] = np.linalg.solve(P[np.ix_(f, f)], -(q[f] + P[np.ix_(f, ~f)] @ x[~f]))
        if np.all(x <= ub + 1e-12) and np.all(x >= lb - 1e-12):
            v = 0.5 * x @ P @ x + q @ x
            if v < best - 1e-13:
                best, arg = v, x
    return arg


@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_qp_is_its_reference_and_the_enumerated_optimum(seed):
    rng = np.random.default_rng(seed)
    P, q, lb, ub = random_qp(rng, 5)
    x, L = np.empty(5), np.empty((5, 5))
    for start in (np.zeros(5), rng.uniform(-1, 1, 5), np.sign(rng.standard_normal(5))):
        assert kernel_qp(P, q, lb, ub, start, 60, x, L)
        np.testing.assert_allclose(x, box_qp_active_set(P, q, lb, ub, start), atol=1e-12)
        np.testing.assert_allclose(x, enumerated(P, q, lb, ub), atol=1e-10)


def test_the_updated_factor_is_the_factor_of_the_free_entries():
    """Entries removed (Givens) and appended (a new row) in turn: ``L L^T = P[free, free]`` each time."""
    from reduction.loop.compiled.mpc_qp import factor, factor_append, factor_delete

    rng = np.random.default_rng(3)
    P = random_qp(rng, 9)[0]
    free, L = np.arange(9), np.zeros((9, 9))
    assert factor(P, free, 9, L)
    f = 9
    for step in range(12):
        if step % 3 == 2:
            j = int(rng.choice(np.setdiff1d(np.arange(9), free[:f])))
            assert factor_append(P, free, f, j, L)
            f += 1
        else:
            factor_delete(free, f, int(rng.integers(f)), L)
            f -= 1
        F, T = free[:f], np.tril(L[:f, :f])
        np.testing.assert_allclose(T @ T.T, P[np.ix_(F, F)], atol=1e-12 * np.abs(P).max())
        assert np.all(np.diag(T) > 0)


def test_the_kernel_qp_stops_at_its_cap_and_refuses_an_indefinite_matrix():
    rng = np.random.default_rng(7)
    P, q, lb, ub = random_qp(rng, 8)
    q = 50 * q  # many bounds to add from the centre
    x, L = np.empty(8), np.empty((8, 8))
    assert box_qp_active_set(P, q, lb, ub, np.zeros(8), max_iter=1) is None
    assert not kernel_qp(P, q, lb, ub, np.zeros(8), 1, x, L)
    bad = P - 2 * np.eye(8) * np.linalg.eigvalsh(P).max()
    assert box_qp_active_set(bad, q, lb, ub, np.zeros(8)) is None
    assert not kernel_qp(bad, q, lb, ub, np.zeros(8), 60, x, L)


#: The modes the kernel covers (besides the default: weighted, hold, the gate of before, warm start).
MODES = [
    {},
    {"output": "reduce"},
    {"mode": "priority", "priority_ratio": 100.0},
    {"gate_margin": 0.002, "gate_release": 0.001},
    {"warm_start": False, "backend": "active-set"},
    {"warm_start": False, "backend": "daqp", "horizon": 0.4},
]


def python_tasks(setup, params):
    """``[(task, reduction)]`` of every call of ``mpc`` in a Python run."""
    strategy, log = make_strategy("mpc", **params), []
    reduce = strategy.reduce
    strategy.reduce = lambda task: (lambda red: (log.append((task, red)), red)[1])(reduce(task))
    simulate(setup, strategy, engine="python")
    return log


@pytest.mark.parametrize("params", MODES[:4])
def test_the_kernel_reduces_the_tasks_of_a_python_run_as_mpc(params):
    """Task by task, the plan carried from step to step: the same held set, values and ``S``."""
    log = python_tasks(study_setup("seed_cases", 0.03, duration=2.4), params)
    kernel, record, active = MPC(**params), None, 0
    for task, red in log:
        got, record = mpc_kernel_reduce(kernel, task, record)
        np.testing.assert_array_equal(got.held, red.held, err_msg=f"step {task.step}")
        np.testing.assert_allclose(got.values[red.held], red.values[red.held], atol=1e-10, rtol=0)
        np.testing.assert_allclose(got.S, red.S, atol=1e-9 * (1 + np.abs(red.S).max(initial=0.0)), rtol=0)
        active += bool(red.info.get("active"))
    assert active > 100  # the runs plan (the gate keeps the others)
    assert record.info[0, 0] == active  # the kernel counted its planning steps


def assert_same_mpc_run(py, cc):
    assert (py.engine, cc.engine) == ("python", "compiled")
    assert (cc.status, cc.message) == (py.status, py.message)
    assert cc.t.size == py.t.size
    for name, tol in (("q", TOL), ("y", TOL), ("u_cmd", TOL_U), ("u", TOL_U), ("servo_error", TOL)):
        np.testing.assert_allclose(getattr(cc, name), getattr(py, name), rtol=0, atol=tol, err_msg=name)
    np.testing.assert_array_equal(cc.held, py.held)
    np.testing.assert_array_equal(cc.reduction_rounds, py.reduction_rounds)
    np.testing.assert_allclose(cc.servo_cost, py.servo_cost, rtol=1e-5, atol=1e-12)
    timed = {k: v for k, v in py.strategy_info.items() if k != "qp_time_us"}  # the kernel does not time its QPs
    assert cc.strategy_info.keys() == timed.keys()
    for key, value in timed.items():
        np.testing.assert_allclose(
            [cc.strategy_info[key]["sum"], cc.strategy_info[key]["max"]], [value["sum"], value["max"]], rtol=1e-6
        )
    assert (cc.strategy_calls, cc.qp_solves) == (py.strategy_calls, py.qp_solves)
    assert py.strategy_info["active"]["sum"] > 50  # the runs plan


def both_engines(setup, params):
    return [simulate(setup, make_strategy("mpc", **params), engine=e) for e in ("python", "compiled")]


@pytest.mark.parametrize("params", MODES)
def test_the_seed_arm_runs_the_same_in_both_engines(params):
    assert_same_mpc_run(*both_engines(study_setup("seed_cases", 0.03, duration=2.4), params))


@pytest.mark.parametrize(
    "study, limit, params",
    [
        ("five_bar", 0.015, {}),
        ("five_bar", 0.015, {"output": "reduce"}),
        ("three_link", 0.04, {}),
        ("three_link", 0.04, {"mode": "priority"}),  # l = 3: the weight ratio
    ],
)
def test_five_bar_and_three_link_run_the_same_in_both_engines(study, limit, params):
    setup = study_setup(study, limit, t_center=1.0, duration=2.0)
    assert_same_mpc_run(*both_engines(setup, params))


def test_a_parameter_the_kernel_does_not_honour_runs_python_or_is_refused():
    setup = study_setup("seed_cases", 0.03, duration=0.1)
    rated = setup.replace(actuator=Actuator(rate_limit=0.5))

    class Tuned(MPC):
        pass

    cases = [
        (setup, make_strategy("mpc", mode="priority"), "priority_ratio=0.0"),  # l = 2: the exact two levels
        (rated, make_strategy("mpc"), "rate limit the controller knows"),
        (setup, Tuned(), "Tuned"),
    ]
    for s, strategy, words in cases:
        assert choose("auto", s, strategy) == "python"
        with pytest.raises(ParameterError, match=words):
            choose("compiled", s, strategy)
    assert choose("auto", setup, make_strategy("mpc", mode="priority", priority_ratio=10.0)) == "compiled"
    assert choose("auto", setup, make_strategy("mpc", output="reduce", backend="daqp")) == "compiled"


def kkt_residual(P, q, lb, ub, x):
    """Largest violation of the box QP's optimality conditions at ``x``: the projected gradient step."""
    g = P @ x + q
    return np.abs(x - np.clip(x - g / np.abs(np.diag(P)).max(), lb, ub)).max()


@pytest.mark.parametrize("backend", ["daqp", "clarabel"])
def test_the_active_set_meets_kkt_on_mpcs_real_qps_where_the_libraries_agree(backend, monkeypatch):
    """The QPs of a seed run: the active set's answer is a KKT point, and the library's optimum is no better.

    (Clarabel's answers differ from the exact optimum by up to ~1e-4 N m in late blocks, along the QP's
    flat directions, at its tolerance; block 0, the torque applied, and the optimal value agree.)
    """
    from reduction.mpc_solve import PlanSolver
    from reduction.qp import make_backend

    seen, solve = [], PlanSolver.solve
    monkeypatch.setattr(
        PlanSolver, "solve", lambda self, P, q, lb, ub, *a: seen.append((P, q, lb, ub)) or solve(self, P, q, lb, ub, *a)
    )
    simulate(study_setup("seed_cases", 0.03, duration=2.4), make_strategy("mpc"), engine="python")
    library = make_backend(backend)
    for P, q, lb, ub in seen[:: max(1, len(seen) // 40)]:
        x = box_qp_active_set(P, q, lb, ub, np.zeros(q.size), max_iter=4 * q.size)
        assert x is not None
        scale = 1 + np.abs(q).max()
        assert kkt_residual(P, q, lb, ub, x) < 1e-9 * scale / np.abs(np.diag(P)).max() + 1e-12
        y = np.clip(library(P, q, lb, ub).x, lb, ub)
        value = lambda z: 0.5 * z @ P @ z + q @ z  # noqa: E731
        assert value(x) <= value(y) + 1e-9 * (1 + abs(value(y)))
        assert value(y) <= value(x) + 1e-6 * (1 + abs(value(x)))  # the library's optimum, to its tolerance
        np.testing.assert_allclose(x[:2], y[:2], atol=1e-4 * (ub - lb).max())  # the torque applied


@pytest.mark.parametrize("study, limit", [("seed_cases", 0.03), ("five_bar", 0.015), ("three_link", 0.04)])
def test_the_compiled_preview_is_the_python_one(study, limit):
    """Newton to the same tolerance, step for step: u_ref to ~2e-12 N m, B_ref to ~1e-13 relative."""
    from reduction.loop.preview import nominal_preview

    setup = study_setup(study, limit, duration=2.0)
    py, cc = (nominal_preview(setup, engine=e) for e in ("python", "compiled"))
    np.testing.assert_array_equal(cc.t, py.t)
    np.testing.assert_allclose(cc.u_ref, py.u_ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(cc.B_ref, py.B_ref, rtol=0, atol=1e-12 * np.abs(py.B_ref).max())
    assert np.abs(py.u_ref).max() > 1e-3 and np.all(np.isfinite(cc.B_ref))
    with pytest.raises(ParameterError, match="engine"):
        nominal_preview(setup, engine="fast")
