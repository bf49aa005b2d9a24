"""``lex``: hand-computed lexicographic optima, the seed on two rows, not the seed on three."""

import numpy as np
import pytest
from bundled import run_setup
from strategy_cases import hand_task, linear_step

import dynamics
from reduction import RunSetup, simulate
from reduction.lex import Lexicographic, level_groups
from reduction.lsq import box_lsq
from reduction.registry import make_strategy
from reduction.seed import SeedClampPriority

BACKENDS = ["active-set", "osqp"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_2x2_one_saturated_input_is_the_seed(backend):
    """B = [[1, 2], [3, 1]], u* = (2, 0), |u| <= 1.

    Level 1 (row 0): (u1 - 2) + 2 u2 = 0 has box points u1 in [0, 1].
    Level 2 on that segment: r1 = 3 (u1 - 2) + u2 = 2.5 u1 - 5, smallest at
    u1 = 1: u = (1, 0.5), T1 held at its upper bound, row 0 kept.
    """
    task = hand_task([[1, 2], [3, 1]], [2, 0], 1.0)
    red = Lexicographic(backend=backend)(task)
    np.testing.assert_array_equal(red.held, [True, False])
    assert red.values[0] == 1.0
    np.testing.assert_array_equal(red.S, [[1.0, 0.0]])
    np.testing.assert_allclose(linear_step(task, red), [1.0, 0.5], atol=1e-9)
    assert red.same_as(SeedClampPriority()(task))


@pytest.mark.parametrize("backend", BACKENDS)
def test_2x2_both_saturated_lex_keeps_level_1_where_the_seed_cannot(backend):
    """B = [[1, -0.5], [0, 1]], u* = (2, 2), |u| <= 1: both torques exceed the box.

    The seed holds both at 1: r0 = -1 + 0.5 = -0.5.  Level 1,
    (u1 - 2) - 0.5 (u2 - 2) = 0, has box points u2 in [-1, 0]; level 2,
    |u2 - 2|, takes u2 = 0: u = (1, 0), r0 = 0, only T1 held.
    """
    task = hand_task([[1, -0.5], [0, 1]], [2, 2], 1.0)
    red = Lexicographic(backend=backend)(task)
    np.testing.assert_array_equal(red.held, [True, False])
    np.testing.assert_array_equal(red.S, [[1.0, 0.0]])
    u = linear_step(task, red)
    np.testing.assert_allclose(u, [1.0, 0.0], atol=1e-9)
    seed = SeedClampPriority()(task)
    assert seed.held.all()
    r_seed = task.B @ (seed.values - task.u_star)
    assert r_seed[0] == pytest.approx(-0.5) and abs((task.B @ (u - task.u_star))[0]) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_3x3_full_rank_level_1_then_least_squares_of_the_rest(backend):
    """B = [[1, 1, 0], [0, 1, 1], [0, 1, -1]], u* = (1.5, 0, 0), |u| <= 1.

    Level 1: du1 + du2 = 0 with u1 <= 1, so du2 in [0.5, 1]; level 2:
    r1^2 + r2^2 = 2 du2^2 + 2 du3^2: du2 = 0.5, du3 = 0, u = (1, 0.5, 0),
    r = (0, 0.5, 0.5).  S: row 0 kept, then the level-2 stationarity in the
    null space of level 1 (the u3 direction): r1 - r2 = 0.  The seed keeps
    rows 0 and 1 instead: u = (1, 0.5, -0.5), r2 = 1.
    """
    task = hand_task([[1, 1, 0], [0, 1, 1], [0, 1, -1]], [1.5, 0, 0], 1.0)
    red = Lexicographic(backend=backend)(task)
    np.testing.assert_array_equal(red.held, [True, False, False])
    assert red.S.shape == (2, 3)
    np.testing.assert_array_equal(red.S[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(np.abs(red.S[1]), [0.0, 2**-0.5, 2**-0.5], atol=1e-12)
    assert red.S[1, 1] * red.S[1, 2] < 0
    u = linear_step(task, red)
    np.testing.assert_allclose(u, [1.0, 0.5, 0.0], atol=1e-9)
    seed = SeedClampPriority()(task)
    u_seed = linear_step(task, seed)
    np.testing.assert_allclose(u_seed, [1.0, 0.5, -0.5], atol=1e-12)
    r, r_seed = task.B @ (u - task.u_star), task.B @ (u_seed - task.u_star)
    assert r[0] == pytest.approx(0.0, abs=1e-9) and r_seed[0] == pytest.approx(0.0, abs=1e-12)
    assert r[1:] @ r[1:] == pytest.approx(0.5) and r_seed[1:] @ r_seed[1:] == pytest.approx(1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_3x3_level_1_out_of_reach_at_a_corner(backend):
    """B = [[1, 1, 0], [0, 1, 1], [1, 0, 1]], u* = (3, 0, 0), |u| <= 1.

    Level 1, |du1 + du2| with du1 in [-4, -2], du2 in [-1, 1]: at best 1, at
    u1 = u2 = 1 only.  Level 2, (1 + du3)^2 + (du3 - 2)^2: du3 = 0.5.  u =
    (1, 1, 0.5); the one free input gets the level-2 stationarity
    r1 + r2 = 0 (level 1 has no free direction).
    """
    task = hand_task([[1, 1, 0], [0, 1, 1], [1, 0, 1]], [3, 0, 0], 1.0)
    red = Lexicographic(backend=backend)(task)
    np.testing.assert_array_equal(red.held, [True, True, False])
    np.testing.assert_array_equal(red.values[:2], [1.0, 1.0])
    np.testing.assert_allclose(np.abs(red.S), [[0.0, 2**-0.5, 2**-0.5]], atol=1e-12)
    assert red.S[0, 1] * red.S[0, 2] > 0
    np.testing.assert_allclose(linear_step(task, red), [1.0, 1.0, 0.5], atol=1e-9)


def test_levels_parameter_groups_rows():
    assert level_groups([2, 1, 2], 3) == [[1], [0, 2]]
    task = hand_task(np.eye(3), [2.0, 0.5, 3.0], 1.0)
    assert Lexicographic().groups(task) == [[0], [1, 2]]
    assert Lexicographic(priority=[2, 0, 1]).groups(task) == [[2], [0, 1]]
    assert Lexicographic(levels=[1, 1, 2]).groups(task) == [[0, 1], [2]]


def random_task(rng, l):
    B = rng.normal(size=(l, l)) * rng.uniform(1, 50)
    upper = rng.uniform(0.02, 0.1, l)
    u_star = rng.uniform(-3, 3, l) * upper
    return hand_task(B, u_star, upper, weights=rng.uniform(0.2, 5.0, l), u_prev=rng.uniform(-upper, upper))


def reference_lex(task, groups):
    """The lexicographic optimum by cvxpy with explicit equalities (an independent solver)."""
    import cvxpy as cp

    u = cp.Variable(task.l)
    cons = [u >= task.lower, u <= task.upper]
    for rows in groups:
        r = task.B[rows] @ (u - task.u_star)
        prob = cp.Problem(cp.Minimize(cp.sum(cp.multiply(task.weights[rows], cp.square(r)))), cons)
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        cons = cons + [task.B[rows] @ u == task.B[rows] @ u.value]
    return u.value


@pytest.mark.parametrize("l", [2, 3, 4])
def test_levels_are_optimal_against_an_independent_solver(l):
    """Level by level, the objective values equal those of cvxpy with explicit equalities.

    The active set is exact; a QP backend carries its tie-breaking
    regularization (1e-7 relative) into the level values.
    """
    tol = {"active-set": 1e-9, "osqp": 1e-5}
    rng = np.random.default_rng(l)
    strategy = {b: Lexicographic(backend=b) for b in BACKENDS}
    for _ in range(25):
        task = random_task(rng, l)
        groups = strategy["active-set"].groups(task)
        ref = reference_lex(task, groups)
        for name, s in strategy.items():
            u, _ = s.solve(task, groups, task.held, task.held_values)
            assert np.all(u <= task.upper) and np.all(u >= task.lower)
            for rows in groups:

                def f(v, rows=rows):
                    return float(np.sum(task.weights[rows] * (task.B[rows] @ (v - task.u_star)) ** 2))

                scale = float(np.sum(task.weights[rows] * (task.B[rows] @ task.u_star) ** 2))
                assert f(u) <= f(ref) + tol[name] * scale, (name, rows)


def test_box_lsq_with_rank_deficient_equalities():
    """Two equal equality rows and a flat direction: the answer is feasible and the KKT point."""
    A, c, w = np.array([[1.0, 0.0, 0.0]]), np.array([5.0]), np.ones(1)
    E = np.array([[0.0, 1.0, 1.0], [0.0, 2.0, 2.0]])
    lb, ub = -np.ones(3), np.ones(3)
    u0 = np.array([0.0, 0.5, -0.5])
    u, _, ok = box_lsq(A, c, w, lb, ub, u0, E, E @ u0)
    assert ok
    np.testing.assert_allclose(u, [1.0, 0.5, -0.5])  # u1 at its bound, the rest untouched (flat)


def seed_arm():
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=3.0, t_center=5.0, x_center=0.0, y=-0.6)
    servo = dynamics.PointTracking(model.n, model.point_names.index("end"), path)
    q0 = [0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588]
    return model, servo, np.array(q0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_seed_case_c_run_is_the_seeds_run(backend):
    model, servo, q0 = seed_arm()
    run = dict(h=0.002, duration=10, P=25, D=10, limits=0.04, priority=[0, 1])
    seed = simulate(
        RunSetup(model, servo, q0, **run), strategy=make_strategy("seed"), engine="python"
    )  # lex: Python loop
    lex = simulate(RunSetup(model, servo, q0, **run), strategy=make_strategy("lex", backend=backend))
    assert seed.status == lex.status == "ok" and seed.held.any()
    np.testing.assert_array_equal(lex.u_cmd, seed.u_cmd)
    np.testing.assert_array_equal(lex.held, seed.held)


def test_three_link_run_differs_from_the_seed():
    """s1 kept as the seed keeps it; s2 and s3 share the rest instead of s2 first."""
    kw = run_setup("three_link", limits=0.04)
    seed = simulate(kw, strategy=make_strategy("seed"))
    lex = simulate(kw, strategy=make_strategy("lex"))
    assert seed.status == lex.status == "ok"
    late = seed.t > 2.0
    e_seed, e_lex = np.abs(seed.servo_error[late]).max(0), np.abs(lex.servo_error[late]).max(0)
    assert abs(e_lex[0] - e_seed[0]) < 1e-5  # level 1: s1 (m)
    assert np.abs(lex.servo_error - seed.servo_error).max() > 5e-3
    assert e_lex[2] < e_seed[2] - 5e-3  # s3 no longer carries all of the saturation
