"""Known answers of every built-in strategy on hand-built tasks (no simulation).

Each task is small enough to solve by hand: a 2x2 ``B`` with one bound active
and a 3x3 ``B`` where redistribution and the active-set optimum part ways;
the box optimum is also found by enumerating every active set.

One table, two engines: every task of this file (:data:`TASKS`) also runs
through each strategy's compiled kernel on the same packed task
(:func:`reduction.loop.engine.kernel_reduce`), which must give the Python
strategy's held set, values and ``S``.
"""

import dataclasses
import itertools

import numpy as np
import pytest

from reduction import Reduction, ServoTask
from reduction.loop.engine import kernel_reduce
from reduction.registry import make_strategy

QP_BACKENDS = ["active-set", "osqp", "clarabel", "cvxpy"]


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


# --- one table, two engines ---

#: Every strategy variant with a kernel.
KERNEL_VARIANTS = [
    ("none", {}),
    ("seed", {}),
    ("row-drop", {}),
    ("row-drop", {"mode": "priority"}),
    ("wls", {}),
    ("wls", {"form": "redistributed"}),
    ("qp", {}),
    ("qp", {"regularization": 1e-3}),
]


def later_round(t, held, values, u_trial):
    """``t`` at round 1: ``held`` at ``values`` by the first round, ``u_trial`` the reduced solve's torque."""
    l = t.l
    return dataclasses.replace(
        t,
        held=np.asarray(held, bool),
        held_values=np.asarray(values, float),
        u_trial=np.asarray(u_trial, float),
        u_prev=np.linspace(-0.5, 0.5, l),
        round=1,
    )


#: The hand-built tasks of this file, and later rounds of them.
TASKS = {
    "2x2 inside": task(B2, [0.5, -0.3]),
    "2x2": task(B2, U2),
    "2x2 priority (1, 0)": task(B2, U2, priority=(1, 0)),
    "2x2 round 1": later_round(task(B2, U2), [True, False], [1.0, 0.0], [1.0, 2.3]),
    "3x3": task(B3, U3),
    "3x3 one violator": task(B3, [0.2, -3.2, 0.5]),
    "3x3 priority (2, 0, 1)": task(B3, U3, priority=(2, 0, 1)),
    "3x3 round 1": later_round(task(B3, [0.2, -3.2, 0.5]), [False, True, False], [0.0, -1.0, 0.0], [1.4, -1.0, 0.3]),
    "3x3 wide box": task(B3, U3, limit=2.0),
}


@pytest.mark.parametrize("name, params", KERNEL_VARIANTS, ids=[f"{n}{p or ''}" for n, p in KERNEL_VARIANTS])
@pytest.mark.parametrize("key", TASKS)
def test_the_kernel_gives_the_python_strategys_answer(name, params, key):
    t = TASKS[key]
    strategy = make_strategy(name, **params)
    py, kc = strategy(t), kernel_reduce(strategy, t)
    np.testing.assert_array_equal(kc.held, py.held)
    np.testing.assert_allclose(kc.values[kc.held], py.values[py.held], rtol=0, atol=1e-9)
    assert kc.S.shape == py.S.shape
    np.testing.assert_allclose(kc.S, py.S, rtol=0, atol=1e-12)


def test_the_table_exercises_every_kernel_path():
    """Not only trivial answers: held inputs, dropped rows and later rounds occur, and the strategies differ."""
    answers = {(n, str(p), k): make_strategy(n, **p)(t) for n, p in KERNEL_VARIANTS for k, t in TASKS.items()}
    assert sum(r.held.any() for r in answers.values()) > len(answers) // 2
    assert any(r.held.all() for r in answers.values())
    assert not answers["row-drop", "{}", "2x2"].same_as(answers["seed", "{}", "2x2"])
    assert not answers["wls", "{}", "3x3"].same_as(answers["wls", str({"form": "redistributed"}), "3x3"])


class ClampAll(make_strategy("seed").__class__):
    """A plugin that subclasses ``seed`` and changes its algorithm."""

    name = "clamp-all"

    def reduce(self, task):
        return Reduction.keep_rows(np.ones(task.l, bool), np.clip(task.u_trial, task.lower, task.upper), [], task.l)


def test_a_subclass_does_not_inherit_its_parents_kernel():
    assert make_strategy("seed").kernel(2) is not None
    assert ClampAll().kernel(2) is None
    with pytest.raises(ValueError, match="no kernel"):
        kernel_reduce(ClampAll(), TASKS["2x2"])


@pytest.mark.parametrize(
    "name, params",
    [("qp", {"backend": b}) for b in QP_BACKENDS[1:]] + [("lex", {}), ("sns", {})],
)
def test_strategies_and_parameters_without_kernel_name_none(name, params):
    assert make_strategy(name, **params).kernel(3) is None
