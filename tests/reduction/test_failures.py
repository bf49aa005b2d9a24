"""A failing strategy is data: the run ends with a status naming it; other runs go on."""

import numpy as np
import pytest
from strategy_cases import seed_run

from reduction import Reduction, ReductionStrategy, simulate
from reduction.qp import BoxQP, QPSolution


class WrongShape(ReductionStrategy):
    name = "wrong-shape"

    def reduce(self, task):
        return Reduction(task.held | True, task.u_star, np.eye(task.l))  # S should be (0, l)


class NonFinite(ReductionStrategy):
    name = "non-finite"

    def reduce(self, task):
        held, values = task.clamped()
        return Reduction.keep_rows(held, np.where(held, np.nan, values), [0], task.l)


class Raises(ReductionStrategy):
    name = "raises"

    def reduce(self, task):
        raise ZeroDivisionError("no idea")


class NotAReduction(ReductionStrategy):
    name = "not-a-reduction"

    def reduce(self, task):
        return {"held": task.held}


class FailingQP(BoxQP):
    name = "failing-qp"

    def __init__(self, **params):
        super().__init__(**params)
        self._backend = lambda P, q, lb, ub: QPSolution(np.full(q.size, np.nan), False, "primal infeasible")
        self._backend.name = "stub"


@pytest.mark.parametrize(
    "strategy, reason",
    [
        (WrongShape(), "S must have shape (0, 2)"),
        (NonFinite(), "non-finite"),
        (Raises(), "raised ZeroDivisionError: no idea"),
        (NotAReduction(), "returned dict, expected a Reduction"),
        (FailingQP(), "QP backend stub failed: status primal infeasible"),
    ],
    ids=lambda v: getattr(v, "name", v)[:20] if not isinstance(v, str) else "",
)
def test_failure_becomes_status_naming_strategy_and_reason(strategy, reason):
    res = simulate(seed_run("C", duration=6.0), strategy=strategy)
    assert res.status == "strategy_failed"
    assert f"strategy {strategy.name!r}" in res.message and reason in res.message
    assert 4.0 < res.t[-1] < 5.0  # ran until the first saturated step, kept those samples
    assert np.all(np.isfinite(res.servo_error))
