"""The spatial arm (dynamics.spatial_systems.spatial_arm) against joint-angle models: Newton-Euler and Pinocchio.

Joint angles: ``psi`` the base yaw about z, ``theta2`` the shoulder and
``theta3`` the elbow, both about the horizontal axis ``w = R_z(psi) e_y``
(positive turns the arm down).  With ``x1 = R_z(psi) e_x``,

    w = (-sin psi, cos psi, 0),  E - S = L2 f(theta2),  end - E = L3 f(theta2 + theta3),
    f(a) = cos(a) x1 - sin(a) z.

The independent model is the recursive Newton-Euler one (Kane's form): the
bodies' angular velocities ``omega1 = psi' z``, ``omega2 = omega1 + theta2' w``,
``omega3 = omega2 + theta3' w`` and accelerations by forward recursion; the
inertial forces ``m a_c`` and moments ``I omega' + omega x I omega`` with
gravity projected on each joint's partial velocities give
``M(theta) theta'' + h(theta, theta') = tau``.  Pinocchio (a test-only
reference) builds the same chain as RZ, RY, RY joints and its ABA gives
``theta''``.  The natural coordinates' accelerations are mapped to the same
``theta''`` by the forward recursion.
"""

import numpy as np
import pytest
from spatial_layout import LAYOUTS, build, in_layout

from dynamics import make_path
from dynamics.systems import SYSTEMS, assemble
from reduction import RunSetup, simulate

Z = np.array([0.0, 0.0, 1.0])
PARAMETER_SETS = [{}, dict(m1=0.8, m2=2.3, m3=0.4, m_end=1.1, L2=0.5, L3=0.3, turret_radius=0.05, gravity=3.0)]


def kinematics(theta, theta_d, theta_dd, p):
    """Positions, velocities and accelerations (3,) of w, E - S, end - E, the bodies' centres and rates."""
    psi, a2, a3 = theta[0], theta[1], theta[1] + theta[2]
    x1 = np.array([np.cos(psi), np.sin(psi), 0.0])
    w = np.array([-np.sin(psi), np.cos(psi), 0.0])
    d = p["L2"] * (np.cos(a2) * x1 - np.sin(a2) * Z)
    e = p["L3"] * (np.cos(a3) * x1 - np.sin(a3) * Z)
    om1, om1_d = theta_d[0] * Z, theta_dd[0] * Z
    w_d = np.cross(om1, w)
    om2 = om1 + theta_d[1] * w
    om2_d = om1_d + theta_dd[1] * w + theta_d[1] * w_d
    om3 = om2 + theta_d[2] * w
    om3_d = om2_d + theta_dd[2] * w + theta_d[2] * w_d

    def acc(om, om_d, r):
        return np.cross(om_d, r) + np.cross(om, np.cross(om, r))

    a_E = acc(om2, om2_d, d)
    return dict(
        w=w,
        d=d,
        e=e,
        w_d=w_d,
        w_dd=acc(om1, om1_d, w),
        d_d=np.cross(om2, d),
        e_d=np.cross(om3, e),
        a_E=a_E,
        a_end=a_E + acc(om3, om3_d, e),
        a_c2=acc(om2, om2_d, d / 2),
        a_c3=a_E + acc(om3, om3_d, e / 2),
        omegas=(om1, om2, om3),
        omega_rates=(om1_d, om2_d, om3_d),
    )


def inertias(k, p):
    """Mass and world inertia tensors (about the centres) of turret, upper arm and forearm."""
    r, h = p["turret_radius"], 2 * p["turret_radius"]
    frame = np.column_stack([k["w"], np.cross(Z, k["w"]), Z])
    turret = frame @ np.diag([(3 * r**2 + h**2) / 12, (3 * r**2 + h**2) / 12, r**2 / 2]) @ frame.T * p["m1"]
    bar = [m * L**2 / 12 * (np.eye(3) - np.outer(u, u) / L**2) for m, L, u in ((p["m2"], p["L2"], k["d"]),)]
    bar += [p["m3"] * p["L3"] ** 2 / 12 * (np.eye(3) - np.outer(k["e"], k["e"]) / p["L3"] ** 2)]
    return turret, bar[0], bar[1]


def newton_euler_residual(theta, theta_d, theta_dd, tau, p):
    """``M theta'' + h - tau`` (3,) by Kane's equations: inertial and gravity forces on partial velocities."""
    k = kinematics(theta, theta_d, theta_dd, p)
    I1, I2, I3 = inertias(k, p)
    g = p["gravity"] * Z
    out = -np.asarray(tau, float)
    for j in range(3):
        # partial velocities: the rates of the bodies and points for theta_j' = 1, the others 0
        pj = kinematics(theta, np.eye(3)[j], np.zeros(3), p)
        om = pj["omegas"]
        v_c2, v_E = np.cross(om[1], k["d"] / 2), np.cross(om[1], k["d"])
        v_c3, v_end = v_E + np.cross(om[2], k["e"] / 2), v_E + np.cross(om[2], k["e"])
        for I, omega, rate, partial in zip((I1, I2, I3), k["omegas"], k["omega_rates"], om):
            out[j] += partial @ (I @ rate + np.cross(omega, I @ omega))
        out[j] += p["m2"] * v_c2 @ (k["a_c2"] + g) + p["m3"] * v_c3 @ (k["a_c3"] + g)
        out[j] += p["m_end"] * v_end @ (k["a_end"] + g)
    return out


def newton_euler_accelerations(theta, theta_d, tau, p):
    h = newton_euler_residual(theta, theta_d, np.zeros(3), np.zeros(3), p)
    M = np.column_stack(
        [newton_euler_residual(theta, np.zeros(3), e, np.zeros(3), {**p, "gravity": 0.0}) for e in np.eye(3)]
    )
    return np.linalg.solve(M, np.asarray(tau, float) - h)


def natural_state(model, theta, theta_d, theta_dd, p):
    """``(q, y, qdd)`` of ``model``, blocks ``[shoulder, w, elbow, end]`` (the shoulder if a coordinate)."""
    k = kinematics(theta, theta_d, theta_dd, p)
    zero, names = np.zeros(3), ("shoulder", None, "elbow", "end")
    q = in_layout(model, zip(names, [zero, k["w"], k["d"], k["d"] + k["e"]]))
    y = in_layout(model, zip(names, [zero, k["w_d"], k["d_d"], k["d_d"] + k["e_d"]]))
    qdd = in_layout(model, zip(names, [zero, k["w_dd"], k["a_E"], k["a_end"]]))
    return q, y, qdd


def random_cases(rng, count=20):
    for _ in range(count):
        theta = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(0.2, 2.8)])
        yield theta, rng.normal(0, 2.0, 3), rng.normal(0, 3.0, 3)


@pytest.mark.parametrize("keep_fixed", LAYOUTS)
@pytest.mark.parametrize("over", PARAMETER_SETS)
def test_accelerations_match_newton_euler_in_joint_angles(rng, over, keep_fixed):
    model = build("spatial_arm", keep_fixed, **over)
    assert (model.n, model.m) == ((12, 9) if keep_fixed else (9, 6))
    p = model.parameters
    assert model.W is not None  # shoulder and elbow torques about the moving axis w
    for theta, theta_d, tau in random_cases(rng):
        theta_dd = newton_euler_accelerations(theta, theta_d, tau, p)
        q, y, qdd_expected = natural_state(model, theta, theta_d, theta_dd, p)
        assert np.abs(model.constraints(q)).max() < 1e-14
        assert np.abs(model.constraint_jacobian(q) @ y).max() < 1e-13
        qdd, _ = model.accelerations(q, y, tau)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=1e-10 * np.abs(qdd_expected).max())


def test_each_torque_and_gravity_separately():
    theta, rest = np.array([0.4, -0.3, 1.1]), np.zeros(3)
    for tau, g in [(np.eye(3)[j], 0.0) for j in range(3)] + [(np.zeros(3), 9.81)]:
        model = SYSTEMS["spatial_arm"].build(gravity=g)
        p = model.parameters
        q, y, qdd_expected = natural_state(model, theta, rest, newton_euler_accelerations(theta, rest, tau, p), p)
        qdd, _ = model.accelerations(q, y, tau)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=1e-10 * np.abs(qdd_expected).max())


def pinocchio_arm(p):
    pin = pytest.importorskip("pinocchio")
    model = pin.Model()
    r, h = p["turret_radius"], 2 * p["turret_radius"]
    turret = pin.Inertia(p["m1"], np.array([0, 0, -r]), p["m1"] * np.diag([(3 * r**2 + h**2) / 12] * 2 + [r**2 / 2]))

    def bar(m, L):
        return pin.Inertia(m, np.array([L / 2, 0, 0]), m * L**2 / 12 * np.diag([0.0, 1.0, 1.0]))

    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "yaw")
    model.appendBodyToJoint(j1, turret, pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3.Identity(), "shoulder")
    model.appendBodyToJoint(j2, bar(p["m2"], p["L2"]), pin.SE3.Identity())
    j3 = model.addJoint(j2, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([p["L2"], 0, 0])), "elbow")
    end = pin.Inertia(p["m_end"], np.array([p["L3"], 0, 0]), np.zeros((3, 3)))
    model.appendBodyToJoint(j3, bar(p["m3"], p["L3"]) + end, pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, 0.0, -p["gravity"]])
    return pin, model


@pytest.mark.parametrize("over", PARAMETER_SETS)
def test_accelerations_match_pinocchio_aba(rng, over):
    model = SYSTEMS["spatial_arm"].build(**over)
    p = model.parameters
    pin, reference = pinocchio_arm(p)
    data = reference.createData()
    for theta, theta_d, tau in random_cases(rng):
        theta_dd = pin.aba(reference, data, theta, theta_d, tau).copy()
        np.testing.assert_allclose(theta_dd, newton_euler_accelerations(theta, theta_d, tau, p), rtol=1e-9, atol=1e-9)
        q, y, qdd_expected = natural_state(model, theta, theta_d, theta_dd, p)
        qdd, _ = model.accelerations(q, y, tau)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=1e-9 * np.abs(qdd_expected).max())


def test_ctc_tracks_a_pick_and_place_cycle():
    entry = SYSTEMS["spatial_arm"]
    model = entry.build()
    path = make_path("pick_and_place", center=(0.45, 0.0, -0.2), heading=90.0, cycle_time=1.0, t_start=0.1)
    servo = entry.servo(model, path)
    q0 = assemble(model, servo, entry.guess, np.zeros(3))
    res = simulate(RunSetup(model, servo, q0, h=0.002, duration=1.2, P=25.0, D=10.0))
    assert res.status == "ok", res.message
    assert res.engine == "compiled"  # the compiled kernels take the quadratic input columns W
    assert np.abs([model.constraints(q) for q in res.q]).max() < 1e-12
    np.testing.assert_allclose(model.point(res.q, "end"), path.evaluate(res.t)[0], atol=5e-3)
    assert np.abs(res.servo_error[res.t > 1.15]).max() < 5e-4


@pytest.mark.parametrize("strategy", ["seed", "qp"])
def test_a_saturating_run_is_the_same_in_the_compiled_and_the_python_loop(strategy):
    """Shoulder and elbow torques quadratic in q (W): the compiled kernels take them, to the reference's 1e-9."""
    from reduction.registry import make_strategy

    entry = SYSTEMS["spatial_arm"]
    model = entry.build()
    path = make_path("pick_and_place", center=(0.45, 0.0, -0.2), heading=90.0, cycle_time=1.0, t_start=0.1)
    servo = entry.servo(model, path)
    q0 = assemble(model, servo, entry.guess, np.zeros(3))
    limits = np.array([6.0, 11.0, 1.0])  # N m: about 0.8 of the unlimited run's peaks (7.6, 14.1, 1.3)
    setup = RunSetup(model, servo, q0, h=0.002, duration=1.2, P=25.0, D=10.0, limits=limits)
    py, cc = (simulate(setup, make_strategy(strategy), engine=engine) for engine in ("python", "compiled"))
    assert (py.engine, cc.engine, py.status, cc.status) == ("python", "compiled", "ok", "ok")
    assert py.held.sum() >= 100  # the limits shaped the run
    np.testing.assert_array_equal(cc.held, py.held)
    for name in ("q", "y", "u_cmd", "u", "servo_error"):
        np.testing.assert_allclose(getattr(cc, name), getattr(py, name), rtol=0, atol=1e-9, equal_nan=True)


def test_an_unreachable_path_is_refused_with_time_and_point():
    from dynamics.errors import WorkspaceError

    entry = SYSTEMS["spatial_arm"]
    model = entry.build()
    servo = entry.servo(model, make_path("pick_and_place", center=(0.7, 0.0, -0.2)))
    with pytest.raises(WorkspaceError, match=r"at t=[0-9.]+ s: point \(.*m from the shoulder"):
        simulate(RunSetup(model, servo, np.asarray(entry.guess, float), h=0.002, duration=1.0, P=25.0, D=10.0))


# the rough pose selects the mode for paths in front of the arm (x > 0); behind it, give a pose there
@pytest.mark.parametrize("center", [(0.45, 0.0, -0.2), (0.3, 0.3, 0.0), (0.4, -0.25, -0.3)])
@pytest.mark.parametrize("heading", [0.0, 90.0])
def test_assembly_from_the_rough_pose_reaches_the_path_start_elbow_up(center, heading):
    entry = SYSTEMS["spatial_arm"]
    model = entry.build()
    servo = entry.servo(model, make_path("pick_and_place", center=center, heading=heading))
    q = assemble(model, servo, entry.guess, [0.002, -0.001, 0.0])
    np.testing.assert_allclose(model.constraints(q), 0, atol=1e-13)
    np.testing.assert_allclose(servo.value(q, 0.0), [0.002, -0.001, 0.0], atol=1e-13)
    S, E, end = (model.point(q, name) for name in ("shoulder", "elbow", "end"))
    w = q[:3]  # q = [w, elbow, end]
    assert np.cross(E - S, end - E) @ w > 0  # the elbow bent downwards (positive theta3): elbow up
