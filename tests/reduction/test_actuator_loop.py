"""Actuator dynamics in the closed loop: rates honoured in every run, delay exact, the reachable box in the task."""

import numpy as np
import pytest
from bundled import run_setup

from dynamics.actuator import Actuator
from dynamics.errors import ParameterError
from reduction import simulate
from reduction.qp import BoxQP
from reduction.registry import get_strategy

RATE = 0.5  # N m/s: binds on the seed's case C after t = 4 s (its torques there change at up to 1.2 N m/s)


@pytest.fixture(scope="module")
def case_c():
    return run_setup("seed_cases", "C")


def _tail(res, after=5.0):
    return np.linalg.norm(res.servo_error[res.t > after], axis=1).max()


def test_an_ideal_actuator_is_the_seed_clipping_source_and_runs_compiled(case_c):
    short = case_c.replace(duration=2.0)
    plain = simulate(short, get_strategy("qp")(), engine="python")
    ideal = simulate(short.replace(actuator=Actuator()), get_strategy("qp")(), engine="python")
    np.testing.assert_array_equal(ideal.q, plain.q)
    np.testing.assert_array_equal(ideal.u, np.clip(plain.u_cmd, short.lower, short.upper))
    assert simulate(short.replace(actuator=Actuator()), get_strategy("qp")()).engine == "compiled"


def test_actuator_dynamics_run_compiled_and_a_python_strategy_still_python(case_c):
    """The compiled loop has the actuator (tests/reduction/test_actuator_engines.py compares the engines)."""
    short = case_c.replace(duration=0.1, actuator=Actuator(delay_steps=1, rate_limit=RATE, time_constant=0.01))
    assert simulate(short, get_strategy("qp")()).engine == "compiled"
    assert simulate(short, get_strategy("lex")()).engine == "python"
    with pytest.raises(ParameterError, match="strategy 'lex'"):
        simulate(short, get_strategy("lex")(), engine="compiled")


@pytest.mark.parametrize("known", [True, False])
@pytest.mark.parametrize("name", ["none", "seed", "qp", "wls", "sns", "lex"])
def test_no_run_ever_exceeds_the_rate(case_c, name, known):
    setup = case_c.replace(duration=7.0, actuator=Actuator(rate_limit=[RATE, 2 * RATE], known=known))
    res = simulate(setup, get_strategy(name)())
    assert res.status == "ok"
    du = np.abs(np.diff(res.u[:-1], axis=0))
    assert np.all(du <= np.array([RATE, 2 * RATE]) * setup.h * (1 + 1e-12))
    assert (du / (np.array([RATE, 2 * RATE]) * setup.h)).max() >= 1 - 1e-9  # it binds
    if known and name != "none":  # the commands themselves stay in the reachable box (none ignores every limit)
        dc = np.abs(np.diff(np.clip(res.u_cmd[:-1], setup.lower, setup.upper), axis=0))
        assert np.all(dc <= np.array([RATE, 2 * RATE]) * setup.h * (1 + 1e-9))


class SpyQP(BoxQP):
    """``qp`` that records the box and previous torque of each task it sees."""

    name = "spy_qp"

    def reduce(self, task):
        self.seen.append((task.lower.copy(), task.upper.copy(), task.u_prev.copy(), task.rate_limit))
        return super().reduce(task)


def test_a_strategy_that_knows_the_rate_sees_the_reachable_box(case_c):
    setup = case_c.replace(duration=7.0, actuator=Actuator(rate_limit=RATE))
    spy = SpyQP()
    spy.seen = []
    simulate(setup, spy)
    assert len(spy.seen) > 50
    for lower, upper, u_prev, rate in spy.seen:
        np.testing.assert_array_equal(rate, [RATE, RATE])
        np.testing.assert_allclose(lower, np.maximum(setup.lower, u_prev - RATE * setup.h), rtol=0, atol=1e-15)
        np.testing.assert_allclose(upper, np.minimum(setup.upper, u_prev + RATE * setup.h), rtol=0, atol=1e-15)
    assert any(np.any(lower > setup.lower) for lower, *_ in spy.seen)  # the rate shrank the box


def test_a_blind_strategy_sees_the_magnitude_box(case_c):
    spy = SpyQP()
    spy.seen = []
    simulate(case_c.replace(duration=7.0, actuator=Actuator(rate_limit=RATE, known=False)), spy)
    assert spy.seen and all(np.array_equal(lo, case_c.lower) and r is None for lo, _, _, r in spy.seen)


@pytest.mark.parametrize("d", [1, 3])
def test_the_delay_is_exactly_d_steps_in_the_loop(case_c, d):
    setup = case_c.replace(duration=1.0, actuator=Actuator(delay_steps=d))
    res = simulate(setup, get_strategy("qp")())
    clipped = np.clip(res.u_cmd[:-1], setup.lower, setup.upper)
    np.testing.assert_array_equal(res.u[d:-1], clipped[:-d])
    np.testing.assert_array_equal(res.u[:d], np.repeat(clipped[:1], d, axis=0))


@pytest.mark.parametrize("name", ["seed", "lex"])
def test_row_dropping_strategies_that_know_the_rate_beat_themselves_blind(case_c, name):
    """Measured on case C at 0.5 N m/s: seed 29.2 mm known against 69.2 blind, lex 69.0 against 69.5 (lex) ..."""
    known = _tail(simulate(case_c.replace(actuator=Actuator(rate_limit=RATE)), get_strategy(name)()))
    blind = _tail(simulate(case_c.replace(actuator=Actuator(rate_limit=RATE, known=False)), get_strategy(name)()))
    assert known < blind
