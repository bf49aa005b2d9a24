"""Conformance suite: every registered strategy (README plugin included), every variant."""

import numpy as np
import pytest
from bundled import run_setup
from strategy_cases import README_STRATEGY, make, make_task, seed_run, strategy_class

from reduction import simulate
from reduction.registry import variants

LIMIT = 0.03  # N m: T1 saturates from about 4.5 s on in the seed scenario


#: Every built-in variant and the README plugin (run from the README's text, never registered,
#: so that no test depends on the order in which the others ran).
VARIANTS = variants() + [(README_STRATEGY, {})]
IDS = [f"{n}{p or ''}" for n, p in VARIANTS]
#: Choices that pick the solver of a QP and nothing else: they act only in steps that solve one.
SOLVER_CHOICES = {"backend", "rate_backend"}
#: mpc's ``rate_backend`` solves only QPs with rate rows, which need a known rate limit: on the runs
#: here (no actuator dynamics) its variants are plain ``mpc`` to the bit, so they run in
#: ``test_mpc_rate.py`` (``test_every_rate_backend_keeps_the_box_and_the_rate``), where the rows bind.
RUN_VARIANTS = [(n, p) for n, p in VARIANTS if "rate_backend" not in p]
RUN_IDS = [f"{n}{p or ''}" for n, p in RUN_VARIANTS]


@pytest.fixture(scope="module", params=RUN_VARIANTS, ids=RUN_IDS)
def variant_run(request):
    name, params = request.param
    kw = seed_run("C", duration=6.5, limits=LIMIT)
    res = simulate(kw, strategy=make(name, params))
    return name, params, res


def test_every_builtin_is_in_the_suite():
    names = {n for n, _ in VARIANTS}
    assert {"none", "seed", "row-drop", "wls", "qp", "lex", "sns", "keep-heaviest"} <= names
    assert ("qp", {"backend": "cvxpy"}) in VARIANTS and ("wls", {"form": "redistributed"}) in VARIANTS
    assert ("lex", {"backend": "osqp"}) in VARIANTS


def test_run_completes_and_applied_torques_stay_in_bounds(variant_run):
    name, params, res = variant_run
    assert res.status == "ok", res.message
    assert np.nanmax(np.abs(res.u)) <= LIMIT
    if strategy_class(name).handles_limits:
        # the strategy itself respects the box: nothing is left to the actuator
        assert np.nanmax(np.abs(res.u_cmd)) <= LIMIT + 1e-9
        assert res.held.any()
    else:
        assert np.nanmax(np.abs(res.u_cmd)) > LIMIT


def test_deterministic(variant_run):
    name, params, res = variant_run
    again = simulate(seed_run("C", duration=6.5, limits=LIMIT), strategy=make(name, params))
    np.testing.assert_array_equal(again.u_cmd, res.u_cmd)
    np.testing.assert_array_equal(again.held, res.held)


@pytest.mark.parametrize("name, params", VARIANTS, ids=IDS)
def test_without_saturation_the_reduction_gives_the_unconstrained_torque(mid_run_state, name, params):
    ctc, (q0, y0, t), full, task = make_task(mid_run_state, 1.0)  # |u*| ~ 0.07 << 1
    red = make(name, params)(task)
    assert not red.held.any()
    step = ctc.solve(q0, y0, t, (full.y, full.lam, full.u), red.held, red.values, red.S)
    assert step.converged
    np.testing.assert_allclose(step.u, full.u, atol=1e-10)


@pytest.mark.parametrize("name, params", VARIANTS, ids=IDS)
def test_handles_l_c_zero(mid_run_state, name, params):
    """Box so small that both torques saturate: l_c = 0 is forward dynamics."""
    ctc, (q0, y0, t), full, task = make_task(mid_run_state, 1e-4)
    assert np.all(np.abs(full.u) > 1e-4)
    strategy = make(name, params)
    if not strategy.handles_limits:
        pytest.skip(f"{name} leaves the limits to the actuator")
    red = strategy(task)
    assert red.held.all() and red.S.shape == (0, 2)
    step = ctc.solve(q0, y0, t, (full.y, full.lam, full.u), red.held, red.values, red.S)
    assert step.converged
    assert np.all(np.abs(step.u) <= 1e-4 + 1e-12)


def test_without_saturation_runs_equal_classical_ctc():
    """Limits never reached: every strategy's run is case A to the bit.

    A run that solves no QP cannot depend on the solver, so of the variants that only choose one
    (:data:`SOLVER_CHOICES`) none runs here; that no QP is solved is asserted (mpc's gate counts them).
    """
    ref = simulate(seed_run("A", duration=6.0), engine="python")
    for name, params in VARIANTS:
        if SOLVER_CHOICES & set(params):
            continue
        res = simulate(seed_run("A", duration=6.0, limits=0.5), make(name, params), engine="python")
        np.testing.assert_array_equal(res.u_cmd, ref.u_cmd, err_msg=name)
        assert not res.held.any() and res.strategy_info.get("qp_solves", {}).get("sum", 0) == 0, name


SYSTEM_STUDIES = ["five_bar", "three_link", "passive_elbow"]


@pytest.fixture(scope="module", params=SYSTEM_STUDIES)
def system_run(request):
    return request.param, run_setup(request.param, duration=6.0)


@pytest.mark.parametrize("name, params", RUN_VARIANTS, ids=RUN_IDS)
def test_every_strategy_keeps_the_bounds_on_every_system(system_run, name, params):
    system, kw = system_run
    res = simulate(kw, strategy=make(name, params))
    assert res.status == "ok", (system, res.message)
    assert np.all(np.abs(res.u[:-1]) <= res.upper)
    if strategy_class(name).handles_limits:
        assert np.nanmax(np.abs(res.u_cmd) - res.upper) <= 1e-9, system
        assert res.held.any()
