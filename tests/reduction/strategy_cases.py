"""Shared pieces of the strategy tests: a real saturated task, the README plugin's class."""

import numpy as np
import pytest
from bundled import run_setup
from readme_examples import README_STRATEGY, readme_strategy_class

from dynamics import CTCStep
from reduction import ServoTask, simulate
from reduction.registry import get_strategy


def strategy_class(name):
    """A built-in strategy's class, or the README plugin's (not registered)."""
    return readme_strategy_class() if name == README_STRATEGY else get_strategy(name)


def make(name, params=None):
    """An instance of :func:`strategy_class` with ``params``."""
    return strategy_class(name)(**(params or {}))


def seed_run(label="C", **over):
    """``simulate`` keyword arguments of a seed case, with overrides."""
    return run_setup("seed_cases", label, **over)


@pytest.fixture(scope="session")
def mid_run_state():
    """A case-A state at t = 4.8 s, where T1* is about 0.07 N m."""
    kw = seed_run("A", duration=4.8)
    res = simulate(kw)
    k = res.t.size - 2
    h = kw.h
    return kw, res.q[k], (res.q[k] - res.q[k - 1]) / h, res.t[k + 1]


def make_task(state, limit):
    """The ServoTask the core builds at the mid-run state for box ``|u| <= limit``."""
    kw, q0, y0, t = state
    ctc = CTCStep(kw.model, kw.servo, kw.P, kw.D, kw.h)
    full = ctc.solve(q0, y0, t)
    B = ctc.servo_sensitivity(q0, y0, t, full)
    l = full.u.size
    lim = np.broadcast_to(np.asarray(limit, float), (l,))
    h = kw.h
    task = ServoTask(
        B=B,
        u_star=full.u,
        u_trial=full.u,
        lower=-lim,
        upper=lim,
        weights=np.ones(l),
        priority=(0, 1),
        u_prev=full.u * 0.9,
        held=np.zeros(l, bool),
        held_values=full.u,
        t=t,
        alpha_des=kw.servo.jacobian(full.q, t) @ (full.y - y0) / h,
        h=h,
        P=kw.P,
        D=kw.D,
    )
    return ctc, (q0, y0, t), full, task


def hand_task(B, u_star, bound, **over):
    """A :class:`ServoTask` from a hand-built ``B`` (l, l), ``u*`` and the box ``|u_j| <= bound``."""
    B = np.asarray(B, float)
    l = B.shape[0]
    lim = np.broadcast_to(np.asarray(bound, float), (l,)).copy()
    u_star = np.asarray(u_star, float)
    fields = dict(
        B=B,
        u_star=u_star,
        u_trial=u_star,
        lower=-lim,
        upper=lim,
        weights=np.ones(l),
        priority=tuple(range(l)),
        u_prev=np.zeros(l),
        held=np.zeros(l, bool),
        held_values=u_star.copy(),
    )
    fields.update(over)
    return ServoTask(**fields)


def linear_step(task, red):
    """The torque (l,) of the linearized reduced step: held inputs at their values, ``S B (u - u*) = 0``."""
    held, free = red.held, ~red.held
    u = np.where(held, red.values, task.u_star)
    if free.any():
        du_H = u[held] - task.u_star[held]
        u[free] += np.linalg.solve(red.S @ task.B[:, free], -red.S @ task.B[:, held] @ du_H)
    return u
