"""The Delta robot (dynamics.spatial_systems.delta) against an independent model in the actuated angles.

Same lumping as the system (Codourey 1998): arm k is a homogeneous bar of
mass ``m_u`` turning by ``theta_k`` (rad, below the horizontal) about its
base axis, with a point mass ``m_E = m_elbow + split m_lower`` at the elbow
``E_k = A_k + L_A (cos theta_k e_k - sin theta_k z)``; the platform is a point
mass ``m_P = m_platform + 3 (1 - split) m_lower`` at ``P``; the forearms are
massless rods, ``f_k = |d_k|^2 - L_B^2 = 0`` with ``d_k = E_k - P - r e_k``.
Lagrange's equations in ``(theta, P)`` with multipliers ``lam_k``:

    (m_u L_A^2 / 3 + m_E L_A^2) theta_k'' + 2 lam_k d_k . E_k,theta
        = T_k + g (m_u L_A / 2 + m_E L_A) cos theta_k
    m_P P'' - 2 sum_k lam_k d_k = -m_P g z
    d_k . (E_k,theta theta_k'' + E_k,thetatheta theta_k'^2 - P'') + |d_k'|^2 = 0

nine linear equations for ``theta''``, ``P''`` and ``lam``.  The natural
coordinates' accelerations must be ``E_k''`` and ``P''`` of that solution.
"""

import re

import numpy as np
import pytest
from spatial_layout import LAYOUTS, build, in_layout

from dynamics import Plant, make_path
from dynamics.errors import WorkspaceError
from dynamics.spatial_systems import delta_directions, delta_elbow_solution
from dynamics.systems import SYSTEMS, assemble
from reduction import RunSetup, simulate

Z = np.array([0.0, 0.0, 1.0])
PARAMETER_SETS = [
    {},
    dict(base=0.15, platform=0.06, upper=0.25, lower=0.6, m_upper=1.1, m_elbow=0.2, m_lower=0.4, m_platform=0.9),
    dict(forearm_split=2 / 3, m_lower=0.5),
]


def elbow(theta, k, p):
    """``E_k``, ``dE/dtheta``, ``d2E/dtheta2`` (3,) each."""
    e = delta_directions(k)[0]
    A, L = p["base"] * e, p["upper"]
    c, s = np.cos(theta), np.sin(theta)
    return A + L * (c * e - s * Z), L * (-s * e - c * Z), L * (-c * e + s * Z)


def platform_point(theta, p, guess=(0.0, 0.0, -0.8)):
    """Forward kinematics: the platform point (3,) below the base, by Newton on the three forearm lengths."""
    P = np.array(guess, float)
    for _ in range(50):
        d = [elbow(theta[k], k, p)[0] - P - p["platform"] * delta_directions(k)[0] for k in range(3)]
        f = np.array([di @ di - p["lower"] ** 2 for di in d])
        P = P + np.linalg.solve(2 * np.array(d), f)  # df/dP = -2 d
        if np.abs(f).max() < 1e-15:
            break
    return P


def angle_model(theta, theta_d, torque, p):
    """``(theta'', P, P', P'', E, E', E'')`` of the lumped Delta (see the module text)."""
    g, L = p["gravity"], p["upper"]
    m_E = p["m_elbow"] + p["forearm_split"] * p["m_lower"]
    m_P = p["m_platform"] + 3 * (1 - p["forearm_split"]) * p["m_lower"]
    P = platform_point(theta, p)
    E, Et, Ett = zip(*[elbow(theta[k], k, p) for k in range(3)])
    d = np.array([E[k] - P - p["platform"] * delta_directions(k)[0] for k in range(3)])
    E_d = np.array([Et[k] * theta_d[k] for k in range(3)])
    P_d = np.linalg.solve(d, np.sum(d * E_d, axis=1))  # d_k . (E_k' - P') = 0
    K = np.zeros((9, 9))  # unknowns [theta'' (3), P'' (3), lam (3)]
    rhs = np.zeros(9)
    inertia = p["m_upper"] * L**2 / 3 + m_E * L**2
    for k in range(3):
        K[k, k], K[k, 6 + k] = inertia, 2 * d[k] @ Et[k]
        rhs[k] = torque[k] + g * (p["m_upper"] * L / 2 + m_E * L) * np.cos(theta[k])
        K[3:6, 6 + k] = -2 * d[k]
        K[6 + k, k], K[6 + k, 3:6] = d[k] @ Et[k], -d[k]
        dd = E_d[k] - P_d
        rhs[6 + k] = -(dd @ dd) - d[k] @ Ett[k] * theta_d[k] ** 2
    K[3:6, 3:6] = m_P * np.eye(3)
    rhs[3:6] = -m_P * g * Z
    x = np.linalg.solve(K, rhs)
    theta_dd, P_dd = x[:3], x[3:6]
    E_dd = np.array([Et[k] * theta_dd[k] + Ett[k] * theta_d[k] ** 2 for k in range(3)])
    return theta_dd, P, P_d, P_dd, np.array(E), E_d, E_dd


def natural_state(model, p, theta, theta_d, torque):
    _, P, P_d, P_dd, E, E_d, E_dd = angle_model(theta, theta_d, torque, p)
    A = np.array([p["base"] * delta_directions(k)[0] for k in range(3)])
    names, zero = ("A1", "A2", "A3", "E1", "E2", "E3", "platform"), np.zeros((3, 3))

    def blocks(a, e, P):  # [A_1, A_2, A_3, E_1, E_2, E_3, P], the A_k if coordinates
        return in_layout(model, zip(names, [*a, *e, P]))

    return blocks(A, E, P), blocks(zero, E_d, P_d), blocks(zero, E_dd, P_dd)


def home_angles(p):
    return np.array([delta_elbow_solution(np.array([[0.0, 0.0, -0.8]]), k, **_geometry(p))[1][0] for k in range(3)])


def _geometry(p):
    return {k: p[k] for k in ("base", "platform", "upper", "lower")}


@pytest.mark.parametrize("keep_fixed", LAYOUTS)
@pytest.mark.parametrize("over", PARAMETER_SETS)
def test_accelerations_match_the_lumped_lagrange_model_in_actuated_angles(rng, over, keep_fixed):
    model = build("delta", keep_fixed, **over)
    assert (model.n, model.m) == ((21, 18) if keep_fixed else (12, 9))
    assert (model.e is None) == keep_fixed  # the torques on E_k - A_k: a constant part -t_k x A_k
    p = model.parameters
    theta0 = home_angles(p)
    for _ in range(15):
        theta = theta0 + rng.uniform(-0.25, 0.25, 3)
        theta_d, torque = rng.normal(0, 2.0, 3), rng.normal(0, 5.0, 3)
        q, y, qdd_expected = natural_state(model, p, theta, theta_d, torque)
        assert np.abs(model.constraints(q)).max() < 1e-13
        assert np.abs(model.constraint_jacobian(q) @ y).max() < 1e-13
        qdd, _ = model.accelerations(q, y, torque)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=1e-10 * np.abs(qdd_expected).max())


def test_each_torque_and_gravity_separately():
    """From rest: unit torques one at a time without gravity, then gravity alone (a sign or a swapped input)."""
    for torque, g in [(np.eye(3)[k], 0.0) for k in range(3)] + [(np.zeros(3), 9.81)]:
        model = SYSTEMS["delta"].build(gravity=g)
        p = model.parameters
        theta = home_angles(p) + np.array([0.1, -0.05, 0.2])
        q, y, qdd_expected = natural_state(model, p, theta, np.zeros(3), torque)
        qdd, _ = model.accelerations(q, y, torque)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=1e-10 * np.abs(qdd_expected).max())


def test_loop_closure_holds_to_round_off_over_a_free_run():
    """The generic solve in the plant (RK4 with projection): 0.4 s of free fall with constant torques."""
    entry = SYSTEMS["delta"]
    model = entry.build()
    q = assemble(model, entry.servo(model, make_path("pick_and_place")), entry.guess, np.zeros(3))
    y, plant = np.zeros(model.n), Plant(model, compiled=False)
    worst = 0.0
    for _ in range(200):
        q, y = plant.step(q, y, np.array([1.0, -2.0, 0.5]), 0.002)
        worst = max(worst, np.abs(model.constraints(q)).max(), np.abs(model.constraint_jacobian(q) @ y).max())
    assert worst < 1e-12
    assert np.linalg.norm(y) > 0.1  # it moved


def test_ctc_tracks_a_pick_and_place_cycle_and_the_loop_stays_closed():
    entry = SYSTEMS["delta"]
    model = entry.build()
    path = make_path("pick_and_place", cycle_time=1.0, t_start=0.1)
    servo = entry.servo(model, path)
    q0 = assemble(model, servo, entry.guess, np.zeros(3))
    res = simulate(RunSetup(model, servo, q0, h=0.002, duration=1.2, P=25.0, D=10.0))
    assert res.status == "ok", res.message
    assert np.abs([model.constraints(q) for q in res.q]).max() < 1e-12
    # unlimited torques: the path is followed up to the backward-Euler step's lag (about 2 mm at 20 m/s^2)
    assert np.abs(res.servo_error).max() < 5e-3
    np.testing.assert_allclose(model.point(res.q, "platform"), path.evaluate(res.t)[0], atol=5e-3)
    assert np.abs(res.servo_error[res.t > 1.15]).max() < 5e-4


@pytest.mark.parametrize(
    "center, message",
    [((0.0, 0.0, -1.2), r"arm [123]'s elbow without a real inverse-kinematics solution"), ((0, 0, 0.1), "below")],
)
def test_an_unreachable_path_is_refused_with_time_and_point(center, message):
    entry = SYSTEMS["delta"]
    model = entry.build()
    servo = entry.servo(model, make_path("pick_and_place", center=center))
    with pytest.raises(WorkspaceError, match=r"at t=[0-9.]+ s: point \(") as err:
        simulate(RunSetup(model, servo, np.asarray(entry.guess, float), h=0.002, duration=1.0, P=25.0, D=10.0))
    assert re.search(message, str(err.value))


def test_reach_agrees_with_the_forward_kinematics():
    """Platform points from random elbow-out angles are reachable and give back those angles."""
    p = SYSTEMS["delta"].build().parameters
    rng = np.random.default_rng(3)
    theta = home_angles(p) + rng.uniform(-0.3, 0.3, (20, 3))
    points = np.array([platform_point(t, p) for t in theta])
    ok, _ = SYSTEMS["delta"].build().reach(points)
    assert ok.all()
    back = np.array([delta_elbow_solution(points, k, **_geometry(p))[1] for k in range(3)]).T
    np.testing.assert_allclose(back, theta, atol=1e-10)


@pytest.mark.parametrize("strategy, limits", [("seed", 20.0), ("qp", 12.0)])
def test_a_saturating_run_is_the_same_in_the_compiled_and_the_python_loop(strategy, limits):
    """The Delta's torques are about fixed axes (no W): the compiled kernels take it, to the reference's 1e-9."""
    from reduction.registry import make_strategy

    entry = SYSTEMS["delta"]
    model = entry.build()
    servo = entry.servo(model, make_path("pick_and_place", cycle_time=0.5, t_start=0.1))
    q0 = assemble(model, servo, entry.guess, np.zeros(3))
    setup = RunSetup(model, servo, q0, h=0.002, duration=0.7, P=25.0, D=10.0, limits=limits)
    py, cc = (simulate(setup, make_strategy(strategy), engine=engine) for engine in ("python", "compiled"))
    assert (py.engine, cc.engine, py.status, cc.status) == ("python", "compiled", "ok", "ok")
    assert py.held.sum() >= 30  # the limits shaped the run
    np.testing.assert_array_equal(cc.held, py.held)
    for name in ("q", "y", "u_cmd", "u", "servo_error"):
        np.testing.assert_allclose(getattr(cc, name), getattr(py, name), rtol=0, atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("z", [-0.7, -0.9, -1.0])
@pytest.mark.parametrize("heading", [0.0, 45.0, 90.0])
def test_assembly_from_the_rough_pose_reaches_the_path_start_elbows_out(z, heading):
    entry = SYSTEMS["delta"]
    model = entry.build()
    servo = entry.servo(model, make_path("pick_and_place", center=(0.0, 0.0, z), heading=heading))
    q = assemble(model, servo, entry.guess, [0.002, -0.001, 0.0])
    np.testing.assert_allclose(model.constraints(q), 0, atol=1e-13)
    np.testing.assert_allclose(servo.value(q, 0.0), [0.002, -0.001, 0.0], atol=1e-13)
    for k in range(3):
        e = delta_directions(k)[0]
        assert (model.point(q, f"E{k + 1}") - model.point(q, f"A{k + 1}")) @ e > 0  # the elbow points outwards
