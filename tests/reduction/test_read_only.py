"""What the loop hands a strategy is read-only, and what a strategy hands back is of the right kind."""

import numpy as np
import pytest
from strategy_cases import make_task, mid_run_state  # noqa: F401  (fixture)

from dynamics.errors import StrategyError
from reduction import Reduction, ReductionStrategy, simulate
from reduction.loop.preview import nominal_preview
from reduction.registry import make_strategy


class WidensItsBox(ReductionStrategy):
    """Writes into the task's bounds (a plugin's mistake, or an attempt)."""

    name = "widens-its-box"

    def reduce(self, task):
        task.upper[:] = 1e3
        return Reduction.keep_all(task.l)


class FloatsForHeld(ReductionStrategy):
    name = "floats-for-held"

    def reduce(self, task):
        return Reduction(np.array([0.7, 0.0]), task.u_star, np.eye(2)[[1]])


def test_a_strategy_cannot_write_into_its_task(mid_run_state):  # noqa: F811
    task = make_task(mid_run_state, 0.04)[-1]
    for name in ("B", "u_star", "lower", "upper", "weights", "u_prev", "held", "held_values"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(task, name)[0] = 0.0
    with pytest.raises(StrategyError, match="widens-its-box.*read-only"):
        WidensItsBox()(task)
    np.testing.assert_array_equal(task.upper, [0.04, 0.04])


def test_held_must_be_booleans(mid_run_state):  # noqa: F811
    with pytest.raises(StrategyError, match="held must be booleans, got dtype float64"):
        FloatsForHeld()(make_task(mid_run_state, 0.04)[-1])


def test_a_box_widening_plugin_fails_its_run_and_the_bounds_hold():
    from bundled import run_setup

    setup = run_setup("seed_cases", "C", duration=6.0)
    res = simulate(setup, WidensItsBox())
    assert res.status == "strategy_failed" and "read-only" in res.message
    assert np.all(np.abs(res.u[:-1]) <= 0.04)


def test_a_plugin_cannot_corrupt_the_shared_preview():
    from bundled import run_setup

    setup = run_setup("seed_cases", "C", duration=1.0)
    preview = nominal_preview(setup)
    before = preview.u_ref.copy()

    class Scribbler(ReductionStrategy):
        name = "scribbler"
        needs_preview = True

        def reset(self, run):
            run.preview.u_ref[:] = 0.0

    with pytest.raises(StrategyError, match=r"reset\(\) raised ValueError: assignment destination is read-only"):
        simulate(setup, Scribbler(), preview=preview)
    np.testing.assert_array_equal(preview.u_ref, before)
    assert simulate(setup, make_strategy("mpc"), preview=preview).status == "ok"
