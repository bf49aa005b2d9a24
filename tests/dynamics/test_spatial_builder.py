"""The spatial builder (dynamics/spatial.py) against rigid-body mechanics and finite differences.

* a body with a general (non-diagonal) inertia tensor and a non-orthogonal
  basis: ``1/2 y^T M y`` is the rigid-body kinetic energy
  ``1/2 m v_c^2 + 1/2 omega . I omega`` and ``Q . y`` the gravity power
  ``-m g v_c,z`` at random motions;
* a torque's generalized force does the virtual work ``tau a . dtheta`` of the
  rotations it acts on (fixed and moving axes, with a reaction);
* the Jacobians of the Delta robot and the spatial arm against central
  differences; the generic solve against the model's own;
* an inertia tensor the body's basis cannot carry is refused, naming the body
  and the component.
"""

import numpy as np
import pytest

from dynamics.errors import ParameterError
from dynamics.model import ConstrainedModel
from dynamics.plant import project
from dynamics.spatial import SpatialSystem
from dynamics.spatial_terms import cross, skew
from dynamics.systems import SYSTEMS

SPATIAL = ["delta", "spatial_arm"]


def rotation(rng):
    """A random rotation matrix (3, 3)."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def physical_inertia(rng, scale=0.02):
    """A random non-diagonal inertia tensor (kg m^2): principal moments within the triangle inequality."""
    a, b = rng.uniform(0.3, 1.0, 2) * scale
    c = rng.uniform(abs(a - b), a + b) * 0.95 + 0.05 * abs(a - b)
    R = rotation(rng)
    return R @ np.diag([a, b, c]) @ R.T


#: body-frame coordinates of the basis vectors of the test body: two points and a unit vector, not orthogonal
B_BODY, C_BODY = np.array([0.3, 0.0, 0.05]), np.array([0.1, 0.25, -0.04])
U_BODY = np.array([0.2, 0.3, 0.6]) / np.linalg.norm([0.2, 0.3, 0.6])


def general_body(mass, com, inertia, g=9.81):
    s = SpatialSystem("body", gravity=g)
    O, B, C, u = s.point("O"), s.point("B"), s.point("C"), s.unit_vector("u")
    s.body("lump", O, [B - O, C - O, u], [B_BODY, C_BODY, U_BODY], mass, com, inertia)
    s.torque("T", axis=s.axis((0, 0, 1)), vector=u, length=1.0)  # a model needs an input
    return s.build()


def test_kinetic_energy_and_gravity_power_of_a_body_with_a_general_inertia_tensor(rng):
    for _ in range(10):
        mass, com, inertia = rng.uniform(0.5, 3.0), rng.normal(0, 0.1, 3), physical_inertia(rng)
        model = general_body(mass, com, inertia)
        R, o, v_o, omega = rotation(rng), rng.normal(size=3), rng.normal(size=3), rng.normal(0, 3, 3)
        body = [np.zeros(3), B_BODY, C_BODY]
        q = np.concatenate([o + R @ p for p in body] + [R @ U_BODY])
        y = np.concatenate([v_o + np.cross(omega, R @ p) for p in body] + [np.cross(omega, R @ U_BODY)])
        v_c = v_o + np.cross(omega, R @ com)
        assert abs(model.constraints(q)).max() < 1e-14  # |u| = 1
        T = 0.5 * mass * v_c @ v_c + 0.5 * omega @ (R @ inertia @ R.T) @ omega
        assert 0.5 * y @ model.mass @ y == pytest.approx(T, rel=1e-12)
        assert model.gravity_force @ y == pytest.approx(-mass * 9.81 * v_c[2], rel=1e-12, abs=1e-12)


def test_a_point_mass_and_a_homogeneous_bar():
    """The bar's mass matrix is PlanarSystem's ``m [[1/3, 1/6], [1/6, 1/3]]`` per direction."""
    s = SpatialSystem("bar", gravity=2.0)
    a, b = s.point("a", mass=0.7), s.point("b")
    s.bar("rod", a, b, length=0.5, mass=0.3)
    s.torque("T", s.axis((0, 0, 1)), b - a, 0.5)
    model = s.build()
    I3 = np.eye(3)
    M = np.block([[(0.3 / 3 + 0.7) * I3, 0.3 / 6 * I3], [0.3 / 6 * I3, 0.3 / 3 * I3]])
    np.testing.assert_allclose(model.mass, M, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(model.gravity_force, [0, 0, -2.0 * (0.7 + 0.15), 0, 0, -2.0 * 0.15], rtol=1e-14)


def fd(f, x, e=1e-6):
    return np.array([(f(x + e * d) - f(x - e * d)) / (2 * e) for d in np.eye(x.size)]).T


def random_state(rng, name, model, spread=0.03):
    q = np.asarray(SYSTEMS[name].guess, float) + rng.normal(0, spread, model.n)
    for _ in range(5):
        q = project(model, q, np.zeros(model.n))[0]
    assert np.abs(model.constraints(q)).max() < 1e-14
    return q, project(model, q, rng.normal(0, 1.0, model.n))[1]


@pytest.mark.parametrize("name", SPATIAL)
def test_jacobians_against_finite_differences(rng, name):
    model = SYSTEMS[name].build(gravity=2.0)
    assert model.dim == 3
    for _ in range(3):
        q, y = random_state(rng, name, model)
        q_any = q + rng.normal(0, 0.05, model.n)  # the tensors hold off the constraint manifold too
        lam, u = rng.normal(0, 1, model.m), rng.normal(0, 1.0, model.l)
        np.testing.assert_allclose(model.constraint_jacobian(q_any), fd(model.constraints, q_any), atol=1e-8)
        np.testing.assert_allclose(
            model.constraint_hessian_product(q_any, lam),
            fd(lambda x: model.constraint_jacobian(x).T @ lam, q_any),
            atol=1e-7,
        )
        np.testing.assert_allclose(
            model.constraint_velocity_term(q, y),
            (model.constraint_jacobian(q + 1e-6 * y) - model.constraint_jacobian(q - 1e-6 * y)) / 2e-6 @ y,
            atol=1e-7,
        )
        np.testing.assert_allclose(
            model.input_matrix_jacobian(q_any, u), fd(lambda x: model.input_matrix(x) @ u, q_any), atol=1e-7
        )
        qdd, lam = model.accelerations(q, y, u)
        np.testing.assert_allclose(qdd, ConstrainedModel.accelerations(model, q, y, u)[0], rtol=1e-11, atol=1e-11)
        Phi = model.constraint_jacobian(q)
        assert np.linalg.matrix_rank(Phi) == model.m == model.n - 3  # independent constraints, 3 degrees of freedom
        np.testing.assert_allclose(Phi @ qdd, -model.constraint_velocity_term(q, y), atol=1e-10)


def rotate_about(axis, angle, v):
    """Rodrigues: ``v`` (3,) turned by ``angle`` (rad) about the unit ``axis``."""
    K = skew(axis)
    return v + np.sin(angle) * K @ v + (1 - np.cos(angle)) * K @ K @ v


@pytest.mark.parametrize("keep_fixed", [False, True])
def test_torques_do_the_virtual_work_of_the_rotations_they_act_on(rng, keep_fixed):
    """A chain ground -(T1 about z)- body 1 (vector w) -(T2 about w)- body 2 (vector d): turning body 2
    alone by dtheta about w does work T2 dtheta; turning both bodies about z (w with them) does T1 dtheta;
    turning body 2 about an axis perpendicular to w does no work.  The fixed point S off the origin, as
    a coordinate (``keep_fixed``) or substituted."""
    s = SpatialSystem("chain", gravity=0.0)
    S0 = np.array([0.1, -0.2, 0.3])
    S, w, E = s.point("S", fixed=S0), s.unit_vector("w"), s.point("E")
    z = s.axis((0, 0, 1))
    s.revolute(z, w)
    s.body("table", S, [w, cross(z.const, w), z], np.eye(3), 2.0, (0, 0, 0), np.diag([0.01, 0.01, 0.02]))
    s.bar("link", S, E, 0.4, 1.0)
    s.revolute(w, E - S)
    s.torque("T1", z, w, 1.0)
    s.torque("T2", w, E - S, 0.4, reaction=cross(z.const, w), reaction_length=1.0)
    model = s.build(keep_fixed=keep_fixed)
    assert model.W is not None and np.any(model.E[0]) and np.any(model.E[1]) != keep_fixed  # E_1: 2 W_1 S
    assert model.n == 9 if keep_fixed else model.n == 6 and model.fixed_points.keys() == {"S"}
    if not keep_fixed:  # the fixed point's position, broadcast
        np.testing.assert_array_equal(model.point(np.zeros((4, model.n)), "S"), np.tile(S0, (4, 1)))
    head = [S0] if keep_fixed else []
    for _ in range(5):
        psi, theta = rng.uniform(-np.pi, np.pi, 2)
        w0 = np.array([-np.sin(psi), np.cos(psi), 0.0])
        d0 = 0.4 * rotate_about(w0, theta, np.array([np.cos(psi), np.sin(psi), 0.0]))
        q = np.concatenate([*head, w0, S0 + d0])
        assert np.abs(model.constraints(q)).max() < 1e-14
        np.testing.assert_array_equal(model.point(q, "E"), S0 + d0)
        H, eps = model.input_matrix(q), 1e-6

        def moved(axis, angle, turn_w):
            w1 = rotate_about(axis, angle, w0) if turn_w else w0
            return np.concatenate([*head, w1, S0 + rotate_about(axis, angle, d0)])

        z3 = np.array([0.0, 0.0, 1.0])
        n_perp = np.cross(w0, d0) / 0.4
        for axis, turn_w, work in ((w0, False, [0, 1]), (z3, True, [1, 0]), (n_perp, False, [0, 0])):
            dq = (moved(axis, eps, turn_w) - moved(axis, -eps, turn_w)) / (2 * eps)
            np.testing.assert_allclose(H.T @ dq, work, atol=1e-8)


def bar_body(name, inertia, basis=1):
    s = SpatialSystem("refuse")
    a, b, u = s.point("a"), s.point("b"), s.unit_vector("u")
    vectors, frame = [b - a, u][:basis], [[0.5, 0, 0], [0, 1, 0]][:basis]
    s.body(name, a, vectors, frame, 1.0, [0.25, 0, 0], inertia)


def test_an_inertia_the_basis_cannot_carry_is_refused_naming_body_and_component():
    bar = np.diag([0.0, 1.0, 1.0]) * 0.5**2 / 12
    bar_body("ok_bar", bar)
    with pytest.raises(ParameterError, match=r"upper\.inertia.*inertia\[0\]\[0\]"):
        bar_body("upper", bar + np.diag([1e-3, 0, 0]))  # mass off the bar's axis: a thick bar needs 3 vectors
    plate = np.diag([1e-3, 2e-3, 3e-3])  # a plate in x-y: I_zz = I_xx + I_yy
    bar_body("plate", plate, basis=2)
    with pytest.raises(ParameterError, match=r"cube\.inertia.*inertia\[2\]\[2\]"):
        bar_body("cube", np.eye(3) * 1e-3, basis=2)
    with pytest.raises(ParameterError, match=r"rod\.inertia.*not a physical inertia tensor"):
        bar_body("rod", np.diag([1.0, 0.1, 0.1]), basis=2)
    with pytest.raises(ParameterError, match=r"lump\.com"):
        general = SpatialSystem("x")
        a, b = general.point("a"), general.point("b")
        general.body("lump", a, [b - a], [[0.5, 0, 0]], 1.0, [0.25, 0.1, 0], bar)


def test_bad_numbers_are_refused_before_anything_runs():
    s = SpatialSystem("bad")
    a, b = s.point("a", fixed=(0, 0, 0)), s.point("b")
    with pytest.raises(ParameterError, match="rod.length"):
        s.bar("rod", a, b, length=-1.0, mass=1.0)
    with pytest.raises(ParameterError, match="bad.c.fixed"):
        s.point("c", fixed=(0, np.nan, 0))
    with pytest.raises(ParameterError, match=r"lump\.inertia.*symmetric"):
        s.body("lump", a, [b - a], [[0.5, 0, 0]], 1.0, [0.25, 0, 0], [[0, 1e-3, 0], [0, 0, 0], [0, 0, 0]])
    with pytest.raises(ParameterError, match=r"lump\.com"):
        s.body("lump", a, [b - a], [[0.5, 0, 0]], 1.0, [np.nan, 0, 0], np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="T.vector"):
        s.torque("T", s.axis((0, 0, 1)), s.axis((1, 0, 0)), 1.0)
    with pytest.raises(ParameterError, match="torque"):
        s.build()
    with pytest.raises(ParameterError, match="gravity"):
        SpatialSystem("g", gravity=np.inf)
    with pytest.raises(ParameterError, match="delta"):
        SYSTEMS["delta"].build(lower=0.0)
    with pytest.raises(ParameterError, match="forearm_split"):
        SYSTEMS["delta"].build(forearm_split=1.5)
    with pytest.raises(ParameterError, match="m_end"):
        SYSTEMS["spatial_arm"].build(m_end=-0.1)


def test_a_coordinate_without_mass_is_refused():
    s = SpatialSystem("massless")
    a, b = s.point("a", fixed=(0, 0, 0)), s.point("b")
    s.unit_vector("w")
    s.bar("rod", a, b, 0.5, 1.0)
    s.torque("T", s.axis((0, 0, 1)), b - a, 0.5)
    with pytest.raises(ParameterError, match=r"\['w'\] belong to no body"):
        s.build()


def test_docs_spatial_builder_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "systems.md").read_text()
    code = re.search(r"<!-- spatial-builder-example -->\s*```python\n(.*?)```", text, re.S).group(1)
    env = {}
    exec(compile(code, "docs/systems.md", "exec"), env)
    assert capsys.readouterr().out.split()[:4] == ["6", "4", "2", "True"]
    model = env["model"]
    # the rod hanging at 30 degrees from the vertical, the table turning: a consistent state steps
    w, d = np.array([0.0, 1.0, 0.0]), 0.5 * np.array([np.sin(0.5), 0.0, -np.cos(0.5)])
    q = np.concatenate([d, w])  # blocks in the order added: tip, w (top is fixed)
    y = project(model, q, np.concatenate([[0.1, 0.2, 0.1], [-0.3, 0, 0]]))[1]
    assert np.abs(model.constraints(q)).max() < 1e-15
    qdd, _ = model.accelerations(q, y, np.array([0.1, -0.2]))
    np.testing.assert_allclose(model.constraint_jacobian(q) @ qdd, -model.constraint_velocity_term(q, y), atol=1e-12)
