"""On every saturated step of the seed scenario, qp and active-set wls are no worse.

The weighted servo error ``sum_j w_j R7_j^2`` of each strategy's nonlinear step
is recorded per step on the same measured states (``dynamics.audit``).
``lex`` promises less: on the priority row alone it is never worse than
``seed``.  ``sns`` promises nothing per step (it keeps the direction of the
task acceleration, not the smallest error); it is a baseline here, which
the optimal strategies beat like any other.
"""

import numpy as np
import pytest
from strategy_cases import seed_run

from reduction.loop.audit import servo_costs_on_reference
from reduction.registry import make_strategy

OPTIMAL = {
    "qp-osqp": ("qp", {"backend": "osqp"}),
    "qp-clarabel": ("qp", {"backend": "clarabel"}),
    "wls-active-set": ("wls", {"form": "active-set"}),
}
BASELINES = {
    "seed": ("seed", {}),
    "wls-redistributed": ("wls", {"form": "redistributed"}),
    "sns": ("sns", {}),
}


@pytest.fixture(scope="module", params=[0.02, 0.03], ids=["0.02Nm", "0.03Nm"])
def costs(request):
    strategies = {k: make_strategy(n, **p) for k, (n, p) in {**OPTIMAL, **BASELINES}.items()}
    run = seed_run("C", duration=6.2, limits=request.param)
    return servo_costs_on_reference(strategies, make_strategy("seed"), run)


def test_steps_are_recorded(costs):
    t, c = costs
    assert t.size > 300
    assert all(v.shape == t.shape and np.all(np.isfinite(v)) for v in c.values())


@pytest.mark.parametrize("optimal", OPTIMAL)
@pytest.mark.parametrize("baseline", BASELINES)
def test_no_larger_weighted_servo_error_on_every_step(costs, optimal, baseline):
    t, c = costs
    tol = 1e-6 * (1 + c[baseline])  # QP tolerance and the nonlinear refinement
    worse = c[optimal] > c[baseline] + tol
    assert not worse.any(), f"{optimal} worse than {baseline} at t = {t[worse][:5]}"


def test_optimal_strategies_are_strictly_better_than_seed_somewhere(costs):
    t, c = costs
    assert np.mean(c["qp-osqp"] < 0.9 * c["seed"]) > 0.5


@pytest.fixture(scope="module", params=[0.02, 0.03], ids=["0.02Nm", "0.03Nm"])
def priority_row_costs(request):
    strategies = {
        "seed": make_strategy("seed"),
        "lex": make_strategy("lex"),
        "lex-osqp": make_strategy("lex", backend="osqp"),
    }
    run = seed_run("C", duration=6.2, limits=request.param)
    return servo_costs_on_reference(strategies, make_strategy("seed"), run, rows=[0])


@pytest.mark.parametrize("lex", ["lex", "lex-osqp"])
def test_lex_never_worse_than_seed_on_the_priority_row(priority_row_costs, lex):
    t, c = priority_row_costs
    assert t.size > 300 and np.all(np.isfinite(c[lex]))
    worse = c[lex] > c["seed"] + 1e-6 * (1 + c["seed"])
    assert not worse.any(), f"{lex} worse than seed on s1 at t = {t[worse][:5]}"
    # where both torques saturate, the seed holds both; lex keeps s1 with one
    assert np.sum(c[lex] < 0.9 * c["seed"]) > 50
