"""Fixed points substituted (:meth:`dynamics.spatial.SpatialSystem.build`) against fixed points as coordinates.

The Delta robot and the spatial arm built both ways (``keep_fixed``) at
random consistent states: the substituted model's mass matrix, input
columns and their Jacobian are the free rows and columns of the other's,
its accelerations and multipliers the same (the fixed coordinates'
accelerations zero), and the closed loop follows the same trajectory.  A
constraint left between fixed points is dropped if it holds and refused if
it does not.
"""

import numpy as np
import pytest
from spatial_layout import build, free_coordinates

from dynamics import make_path, project
from dynamics.errors import ParameterError
from dynamics.spatial import SpatialSystem
from dynamics.systems import SYSTEMS, assemble
from reduction import RunSetup, simulate

CASES = [
    ("delta", {}),
    ("delta", dict(base=0.15, platform=0.06, upper=0.25, lower=0.6, m_upper=1.1, gravity=3.0)),
    ("spatial_arm", {}),
    ("spatial_arm", dict(m1=0.8, m2=2.3, L2=0.5, L3=0.3, gravity=3.0)),
]


def both(name, params):
    """``(full, reduced, free)``: the system with its fixed points as coordinates, substituted, and the map."""
    full, reduced = build(name, True, **params), build(name, False, **params)
    return full, reduced, free_coordinates(full, reduced)


def lift(full, reduced, free, q, y):
    """``(q, y)`` of ``full`` from those of ``reduced``: the fixed points at their positions, at rest."""
    q_full, y_full = np.zeros(full.n), np.zeros(full.n)
    q_full[free], y_full[free] = q, y
    for name, position in reduced.fixed_points.items():
        i = full.point_index[full.point_names.index(name)]
        q_full[i : i + 3] = position
    return q_full, y_full


def states(rng, name, model, count=6, spread=0.03):
    for _ in range(count):
        q = np.asarray(SYSTEMS[name].guess, float) + rng.normal(0, spread, model.n)
        for _ in range(5):
            q = project(model, q, np.zeros(model.n))[0]
        yield q, project(model, q, rng.normal(0, 1.0, model.n))[1]


@pytest.mark.parametrize(("name", "params"), CASES)
def test_the_substituted_model_is_the_free_part_of_the_one_with_fixed_coordinates(rng, name, params):
    full, reduced, free = both(name, params)
    fixed = np.setdiff1d(np.arange(full.n), free)
    assert full.n - reduced.n == full.m - reduced.m == 3 * len(reduced.fixed_points) > 0
    np.testing.assert_array_equal(reduced.mass, full.mass[np.ix_(free, free)])
    np.testing.assert_array_equal(reduced.gravity_force, full.gravity_force[free])
    for point in reduced.point_names:
        if point not in reduced.fixed_points:
            assert (
                free[reduced.point_index[reduced.point_names.index(point)]]
                == full.point_index[full.point_names.index(point)]
            )
    for q, y in states(rng, name, reduced):
        q_full, y_full = lift(full, reduced, free, q, y)
        assert np.abs(full.constraints(q_full)).max() < 1e-13
        u = rng.normal(0, 3.0, reduced.l)
        H, H_full = reduced.input_matrix(q), full.input_matrix(q_full)
        np.testing.assert_allclose(H, H_full[free], rtol=1e-13, atol=1e-13 * np.abs(H).max())
        K, K_full = reduced.input_matrix_jacobian(q, u), full.input_matrix_jacobian(q_full, u)
        np.testing.assert_allclose(K, K_full[np.ix_(free, free)], rtol=1e-13, atol=1e-13 * np.abs(K).max())
        qdd, lam = reduced.accelerations(q, y, u)
        qdd_full, lam_full = full.accelerations(q_full, y_full, u)
        scale = np.abs(qdd_full).max()
        np.testing.assert_allclose(qdd, qdd_full[free], rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(qdd_full[fixed], 0.0, atol=1e-11 * scale)
        moving = np.any(full.constraint_jacobian(q_full)[:, free] != 0, axis=1)  # the constraints kept
        assert moving.sum() == reduced.m
        q_any = q + rng.normal(0, 0.05, reduced.n)  # the folded b and c hold off the constraint manifold too
        phi_full = full.constraints(lift(full, reduced, free, q_any, y)[0])
        np.testing.assert_allclose(reduced.constraints(q_any), phi_full[moving], rtol=0, atol=1e-14)
        np.testing.assert_allclose(phi_full[~moving], 0.0, atol=1e-15)
        np.testing.assert_allclose(lam, lam_full[moving], rtol=0, atol=1e-11 * np.abs(lam_full).max())


@pytest.mark.parametrize(("name", "center"), [("delta", (0.0, 0.0, -0.9)), ("spatial_arm", (0.45, 0.0, -0.2))])
def test_the_closed_loop_follows_the_same_trajectory(name, center):
    """CTC on a pick-and-place cycle with saturating torques, compiled loop, both layouts."""
    from reduction.registry import make_strategy

    entry = SYSTEMS[name]
    path = make_path("pick_and_place", center=center, heading=90.0, cycle_time=1.0, t_start=0.1)
    full, reduced, free = both(name, {})
    guesses = (lift(full, reduced, free, np.asarray(entry.guess, float), np.zeros(reduced.n))[0], entry.guess)
    runs, limits = [], None
    for model, guess in zip((full, reduced), guesses):
        servo = entry.servo(model, path)
        q0 = assemble(model, servo, guess, np.zeros(3))
        if limits is None:  # about 0.8 of the unlimited run's peaks
            unlimited = simulate(RunSetup(model, servo, q0, h=0.002, duration=0.6, P=25.0, D=10.0))
            limits = 0.8 * np.nanmax(np.abs(unlimited.u), axis=0)
        setup = RunSetup(model, servo, q0, h=0.002, duration=0.6, P=25.0, D=10.0, limits=limits)
        runs.append(simulate(setup, make_strategy("qp")))
    a, b = runs
    assert a.status == b.status == "ok" and a.engine == b.engine == "compiled"
    assert b.held.sum() >= 20
    np.testing.assert_array_equal(a.held, b.held)
    np.testing.assert_allclose(a.q[:, free], b.q, rtol=0, atol=1e-9)
    for field in ("u", "servo_error"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=1e-9)


def test_a_constraint_left_between_fixed_points_is_dropped_if_it_holds_and_refused_if_not():
    def system(distance):
        s = SpatialSystem("pinned", gravity=1.0)
        a, b, c = s.point("a", fixed=(0, 0, 0)), s.point("b", fixed=(0.3, 0.4, 0), mass=0.1), s.point("c")
        s.distance(a, b, distance, "ab")
        s.bar("rod", a, c, 0.5, 1.0)
        s.torque("T", s.axis((0, 0, 1)), c - a, 0.5)
        return s

    model = system(0.5).build()
    assert (model.n, model.m) == (3, 1) and set(model.fixed_points) == {"a", "b"}
    assert system(0.5).build(keep_fixed=True).m == 8
    with pytest.raises(ParameterError, match="pinned: constraint 0 between fixed points fails by"):
        system(0.6).build()


def test_a_fixed_point_answers_its_position_and_is_refused_as_a_task():
    from dynamics.spatial_systems import tracked_point_servo

    model = SYSTEMS["delta"].build()
    q = np.tile(np.asarray(SYSTEMS["delta"].guess, float), (5, 1))
    np.testing.assert_array_equal(model.point(q, "A2"), np.tile(model.fixed_points["A2"], (5, 1)))
    np.testing.assert_array_equal(model.point(q, "E1"), q[:, :3])
    with pytest.raises(ParameterError, match="'A1' is fixed"):
        tracked_point_servo(model, make_path("pick_and_place", center=(0.0, 0.0, -0.9)), "A1")
