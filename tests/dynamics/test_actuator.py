"""Actuator dynamics (dynamics/actuator.py): delay, lag and rate limit against signals with known answers."""

import numpy as np
import pytest
from scipy import signal

from dynamics.actuator import Actuator, reachable_box
from dynamics.errors import ParameterError

BOX = (np.full(2, -10.0), np.full(2, 10.0))


def _applied(actuator, commands, h=0.01):
    state = actuator.start(*BOX, h)
    return np.array([state.apply(c) for c in commands])


def test_an_ideal_actuator_clips_and_does_nothing_else():
    commands = np.random.default_rng(1).normal(0, 8, (50, 2))
    assert Actuator().is_ideal
    np.testing.assert_array_equal(_applied(Actuator(), commands), np.clip(commands, *BOX))


@pytest.mark.parametrize("d", [1, 2, 5])
def test_a_delay_is_exactly_d_steps_with_the_first_command_held_before(d):
    commands = np.random.default_rng(d).uniform(-5, 5, (30, 2))
    u = _applied(Actuator(delay_steps=d), commands)
    np.testing.assert_array_equal(u[d:], commands[:-d])
    np.testing.assert_array_equal(u[:d], np.repeat(commands[:1], d, axis=0))


def test_the_lag_holds_the_mean_over_each_step_of_tau_dx_dt_eq_v_minus_x():
    h, tau = 0.01, 0.05
    commands = np.vstack([np.zeros((1, 2)), np.ones((40, 2))])  # at rest, then a unit step from t_1
    u = _applied(Actuator(time_constant=tau), commands, h)
    k = np.arange(1, 41)
    mean = 1 - np.exp(-(k - 1) * h / tau) * tau / h * (1 - np.exp(-h / tau))  # the analytic step mean
    np.testing.assert_allclose(u[1:, 0], mean, rtol=0, atol=1e-14)
    # independently: scipy's continuous response of 1 / (tau s + 1), averaged over each step on a fine grid
    t = np.linspace(h, 41 * h, 40 * 2000 + 1)
    _, x, _ = signal.lsim(([1.0], [tau, 1.0]), np.ones_like(t), t - h)
    means = [np.trapezoid(x[i * 2000 : (i + 1) * 2000 + 1], dx=h / 2000) / h for i in range(40)]
    np.testing.assert_allclose(u[1:, 0], means, atol=1e-8)


def test_a_lagged_rate_limited_torque_keeps_the_rate_and_the_box():
    h, rate = 0.01, 30.0
    commands = np.random.default_rng(5).uniform(-15, 15, (400, 2))
    u = _applied(Actuator(rate_limit=rate, time_constant=0.02, delay_steps=1), commands, h)
    assert np.all(np.abs(np.diff(u, axis=0)) <= rate * h * (1 + 1e-12))
    assert np.all(np.abs(u) <= 10.0)


def test_a_rate_limit_is_honoured_to_round_off_and_reached_when_it_binds():
    h, rate = 0.01, np.array([20.0, 5.0])
    commands = np.random.default_rng(3).uniform(-12, 12, (300, 2))
    u = _applied(Actuator(rate_limit=rate), commands, h)
    du = np.abs(np.diff(u, axis=0))
    assert np.all(du <= rate * h * (1 + 1e-12))
    assert np.all(du.max(axis=0) >= rate * h * (1 - 1e-12))  # it binds
    assert np.all(np.abs(u) <= 10.0)


def test_a_rate_limit_that_does_not_bind_changes_nothing():
    commands = np.cumsum(np.full((20, 2), 0.01), axis=0)
    np.testing.assert_array_equal(_applied(Actuator(rate_limit=100.0), commands), commands)


def test_the_reachable_box_is_the_limits_intersected_with_the_rate_step():
    lo, hi = reachable_box(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([0.95, 0.0]), np.array([0.1, 0.1]))
    np.testing.assert_allclose(lo, [0.85, -0.1])
    np.testing.assert_allclose(hi, [1.0, 0.1])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(delay_steps=-1), "delay_steps"),
        (dict(delay_steps=True), "delay_steps"),
        (dict(delay_steps=1.5), "delay_steps"),
        (dict(rate_limit=0.0), "rate_limit"),
        (dict(rate_limit=[1.0, 2.0, 3.0]), "rate_limit"),
        (dict(rate_limit=float("nan")), "rate_limit"),
        (dict(time_constant=-0.1), "time_constant"),
        (dict(time_constant=float("inf")), "time_constant"),
        (dict(known="yes"), "known"),
    ],
)
def test_bad_parameters_name_their_field(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        Actuator(**kwargs).check(2, 0.01)
