"""Known answers of every built-in strategy on hand-built tasks (no simulation).

Each task is small enough to solve by hand: a 2x2 ``B`` with one bound active
and a 3x3 ``B`` where redistribution and the active-set optimum part ways;
the box optimum is also found by enumerating every active set.
"""

import itertools

import numpy as np
import pytest

from reduction import Reduction, ServoTask
from reduction.registry import make_strategy

QP_BACKENDS = ["osqp", "clarabel", "cvxpy"]


def task(B, u_star, limit=1.0, priority=None):
    B, u_star = np.asarray(B, float), np.asarray(u_star, float)
    l = u_star.size
    return ServoTask(
        B=B,
        u_star=u_star,
        u_trial=u_star,
        lower=-np.full(l, limit),
        upper=np.full(l, limit),
        weights=np.ones(l),
        priority=tuple(range(l)) if priority is None else tuple(priority),
        u_prev=np.zeros(l),
        held=np.zeros(l, bool),
        held_values=np.zeros(l),
    )


def box_optimum(t):
    """``argmin ||B (u - u*)||^2`` over the box by enumerating every lower/free/upper pattern."""
    best, arg = np.inf, None
    for sides in itertools.product((-1, 0, 1), repeat=t.l):
        sides = np.array(sides)
        u = t.predicted(sides != 0, np.where(sides > 0, t.upper, t.lower))
        if np.all(u <= t.upper + 1e-12) and np.all(u >= t.lower - 1e-12) and t.cost(u) < best - 1e-15:
            best, arg = t.cost(u), u
    return arg


def linear_answer(t, red):
    """The torque the reduced linearized step gives: held values, ``S B (u - u*) = 0`` for the rest."""
    u = np.where(red.held, red.values, t.u_star)
    free = ~red.held
    if free.any():
        SB = red.S @ t.B
        u[free] += np.linalg.solve(SB[:, free], -SB[:, red.held] @ (red.values[red.held] - t.u_star[red.held]))
    return u


# 2x2: u1* = 2 leaves the box |u| <= 1, u2* = 0.3 inside.
B2, U2 = [[1.0, 0.5], [0.0, 1.0]], [2.0, 0.3]


def test_inside_the_box_every_strategy_keeps_the_classical_step():
    t = task(B2, [0.5, -0.3])
    for name, params in [("seed", {}), ("row-drop", {}), ("wls", {}), ("wls", {"form": "redistributed"})] + [
        ("qp", {"backend": b}) for b in QP_BACKENDS
    ]:
        red = make_strategy(name, **params)(t)
        assert not red.held.any(), name
        np.testing.assert_allclose(linear_answer(t, red), t.u_star, atol=1e-6, err_msg=name)


@pytest.mark.parametrize("name, params", [("seed", {}), ("row-drop", {"mode": "priority"})])
def test_clamp_and_keep_the_first_row(name, params):
    red = make_strategy(name, **params)(task(B2, U2))
    np.testing.assert_array_equal(red.held, [True, False])
    assert red.values[0] == 1.0
    np.testing.assert_array_equal(red.S, [[1.0, 0.0]])
    # keeping s1 with u1 = 1: 1 * (1 - 2) + 0.5 d = 0, so u2 = 0.3 + 2
    np.testing.assert_allclose(linear_answer(task(B2, U2), red), [1.0, 2.3])


def test_priority_order_decides_the_kept_row():
    red = make_strategy("seed")(task(B2, U2, priority=(1, 0)))
    np.testing.assert_array_equal(red.S, [[0.0, 1.0]])
    np.testing.assert_allclose(linear_answer(task(B2, U2), red), [1.0, 0.3])


def test_row_drop_best_keeps_the_row_with_the_smaller_linearized_error():
    # keeping s1 leaves r = (0, 2): cost 4; keeping s2 leaves r = (-1, 0): cost 1
    red = make_strategy("row-drop", mode="best")(task(B2, U2))
    np.testing.assert_array_equal(red.held, [True, False])
    np.testing.assert_array_equal(red.S, [[0.0, 1.0]])


@pytest.mark.parametrize(
    "name, params",
    [("wls", {}), ("wls", {"form": "redistributed"})] + [("qp", {"backend": b}) for b in QP_BACKENDS],
)
def test_least_squares_strategies_find_the_hand_computed_optimum(name, params):
    # u1 = 1; min (-1 + 0.5 d)^2 + d^2 gives d = 0.4, so u2 = 0.7 (inside the box)
    t = task(B2, U2)
    red = make_strategy(name, **params)(t)
    np.testing.assert_array_equal(red.held, [True, False])
    np.testing.assert_allclose(red.S, [[0.5, 1.0]], atol=1e-12)  # S = B_F^T W
    np.testing.assert_allclose(linear_answer(t, red), [1.0, 0.7], atol=1e-6)


def test_ignore_limits_is_the_classical_step():
    red = make_strategy("none")(task(B2, U2))
    assert isinstance(red, Reduction) and red.is_identity


# 3x3: redistribution clamps u2 and u3 and then cannot release them; the box optimum differs.
B3 = [[1.1, -0.1, -0.3], [1.6, -1.3, -0.6], [-0.5, 0.6, -0.7]]
U3 = [-1.2, -3.2, 1.5]


def hand_optimum_3():
    """u2 = -1, u3 = +1 held; u1 from the 1-d least squares ``b1 . (b1 d + B_23 D_23) = 0``."""
    B, u = np.array(B3), np.array(U3)
    rest = B[:, 1:] @ (np.array([-1.0, 1.0]) - u[1:])
    d = -(B[:, 0] @ rest) / (B[:, 0] @ B[:, 0])
    return np.array([u[0] + d, -1.0, 1.0])


def test_the_3x3_hand_optimum_is_the_enumerated_box_optimum():
    np.testing.assert_allclose(box_optimum(task(B3, U3)), hand_optimum_3(), atol=1e-12)


@pytest.mark.parametrize("name, params", [("wls", {})] + [("qp", {"backend": b}) for b in QP_BACKENDS])
def test_box_optimal_strategies_on_3x3(name, params):
    t = task(B3, U3)
    red = make_strategy(name, **params)(t)
    np.testing.assert_array_equal(red.held, [False, True, True])
    np.testing.assert_allclose(linear_answer(t, red), hand_optimum_3(), atol=1e-6)


def test_redistribution_is_worse_than_the_optimum_on_3x3():
    t = task(B3, U3)
    u = linear_answer(t, make_strategy("wls", form="redistributed")(t))
    assert np.all(np.abs(u) <= 1.0 + 1e-12)
    assert t.cost(u) > 2.0 * t.cost(hand_optimum_3())


def test_seed_on_3x3_clamps_every_violator_and_keeps_no_row():
    # all three of u* = (-1.2, -3.2, 1.5) leave |u| <= 1: held at the bounds they crossed, l_c = 0
    red = make_strategy("seed")(task(B3, U3))
    np.testing.assert_array_equal(red.held, [True, True, True])
    np.testing.assert_array_equal(red.values, [-1.0, -1.0, 1.0])
    assert red.S.shape == (0, 3)


def test_seed_on_3x3_with_one_violator_keeps_the_first_two_rows():
    red = make_strategy("seed")(task(B3, [0.2, -3.2, 0.5]))
    np.testing.assert_array_equal(red.held, [False, True, False])
    np.testing.assert_array_equal(red.S, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
