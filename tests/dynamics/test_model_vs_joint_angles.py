"""The natural-coordinate arm against an independent joint-angle derivation.

Minimal coordinates: ``theta1`` is the absolute angle of bar 1 from the x
axis, ``theta2`` the elbow angle of bar 2 relative to bar 1, so bar 2 points
along ``phi = theta1 + theta2``.  Both bars are homogeneous (centroidal
inertia ``m L^2 / 12``); gravity ``g`` acts along -y on the bar centres; T1
does work on ``theta1`` and T2 on ``theta2``.  Lagrange's equations give

    M(theta2) theta'' + c(theta2, theta') + g(theta) = [T1, T2]

with (``k = m2 L1 L2 / 2``)

    M11 = m1 L1^2/3 + m2 (L1^2 + L2^2/3 + L1 L2 cos theta2)
    M12 = m2 (L2^2/3 + L1 L2 cos(theta2) / 2),   M22 = m2 L2^2 / 3
    c1  = -k sin(theta2) (2 theta1' theta2' + theta2'^2),   c2 = k sin(theta2) theta1'^2
    g1  = g (m1 L1/2 cos theta1 + m2 (L1 cos theta1 + L2/2 cos phi)),   g2 = g m2 L2/2 cos phi
"""

import numpy as np
import pytest

from dynamics import two_link_arm

#: (m1, m2, L1, L2): the seed's arm and unequal masses and lengths.
PARAMETER_SETS = [
    (0.2, 0.2, 0.4, 0.4),
    (0.5, 0.15, 0.3, 0.55),
    (1.3, 2.1, 0.7, 0.25),
    (0.05, 0.8, 1.2, 0.9),
]
GRAVITIES = [0.0, 9.81]
#: Relative tolerance on the accelerations.
RTOL = 1e-9


def joint_angle_accelerations(theta, theta_d, torque, m1, m2, L1, L2, g):
    """Joint accelerations ``theta''`` (rad/s^2) of the two-link arm.

    Parameters
    ----------
    theta, theta_d : ndarray, shape (2,)
        ``[theta1, theta2]`` (rad) and their rates (rad/s).
    torque : ndarray, shape (2,)
        ``[T1, T2]`` (N m).
    m1, m2, L1, L2, g : float
        Masses (kg), lengths (m), gravitational acceleration (m/s^2).
    """
    th1, th2 = theta
    w1, w2 = theta_d
    phi = th1 + th2
    c2, s2 = np.cos(th2), np.sin(th2)
    k = m2 * L1 * L2 / 2
    M = np.array(
        [
            [m1 * L1**2 / 3 + m2 * (L1**2 + L2**2 / 3 + L1 * L2 * c2), m2 * (L2**2 / 3 + L1 * L2 * c2 / 2)],
            [m2 * (L2**2 / 3 + L1 * L2 * c2 / 2), m2 * L2**2 / 3],
        ]
    )
    coriolis = np.array([-k * s2 * (2 * w1 * w2 + w2**2), k * s2 * w1**2])
    gravity = g * np.array(
        [m1 * L1 / 2 * np.cos(th1) + m2 * (L1 * np.cos(th1) + L2 / 2 * np.cos(phi)), m2 * L2 / 2 * np.cos(phi)]
    )
    return np.linalg.solve(M, torque - coriolis - gravity)


def natural_coordinates(theta, theta_d, theta_dd, L1, L2):
    """Map a joint-angle state to ``q``, ``qd``, ``qdd`` (6,) of ``[x1, y1, x2, y2, x3, y3]``.

    ``q = r(theta)``, ``qd = J theta'``, ``qdd = J theta'' + J' theta'`` with
    ``J = dr/dtheta`` (6, 2).
    """
    th1, th2 = theta
    w1, w2 = theta_d
    phi, w_phi = th1 + th2, w1 + w2
    c1, s1, cp, sp = np.cos(th1), np.sin(th1), np.cos(phi), np.sin(phi)
    q = np.array([0.0, 0.0, L1 * c1, L1 * s1, L1 * c1 + L2 * cp, L1 * s1 + L2 * sp])
    J = np.array(
        [
            [0.0, 0.0],
            [0.0, 0.0],
            [-L1 * s1, 0.0],
            [L1 * c1, 0.0],
            [-L1 * s1 - L2 * sp, -L2 * sp],
            [L1 * c1 + L2 * cp, L2 * cp],
        ]
    )
    J_dot_theta_d = np.array(
        [
            0.0,
            0.0,
            -L1 * c1 * w1**2,
            -L1 * s1 * w1**2,
            -L1 * c1 * w1**2 - L2 * cp * w_phi**2,
            -L1 * s1 * w1**2 - L2 * sp * w_phi**2,
        ]
    )
    return q, J @ theta_d, J @ theta_dd + J_dot_theta_d


def random_cases(rng, count=25):
    """Random joint states (anywhere on the circle) and torques (N m)."""
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, 2.0, 2), rng.normal(0.0, 0.2, 2)


@pytest.mark.parametrize("g", GRAVITIES)
@pytest.mark.parametrize("params", PARAMETER_SETS)
def test_accelerations_match_joint_angle_lagrangian(params, g):
    m1, m2, L1, L2 = params
    model = two_link_arm(m1=m1, m2=m2, L1=L1, L2=L2, gravity=g)
    rng = np.random.default_rng([round(1000 * x) for x in (*params, g)])
    for theta, theta_d, torque in random_cases(rng):
        theta_dd = joint_angle_accelerations(theta, theta_d, torque, m1, m2, L1, L2, g)
        q, y, qdd_expected = natural_coordinates(theta, theta_d, theta_dd, L1, L2)
        qdd, _ = model.accelerations(q, y, torque)
        scale = np.max(np.abs(qdd_expected)) + 1e-12
        np.testing.assert_allclose(
            qdd,
            qdd_expected,
            rtol=0,
            atol=RTOL * scale,
            err_msg=f"theta={theta}, theta_d={theta_d}, u={torque}, params={params}, g={g}",
        )


@pytest.mark.parametrize("params", PARAMETER_SETS[:2])
def test_each_torque_and_gravity_separately(params):
    """Unit torques T1, T2 and gravity alone, from rest: catches a sign or a swapped input."""
    m1, m2, L1, L2 = params
    theta, rest = np.array([0.7, -1.9]), np.zeros(2)
    cases = [(np.array([1.0, 0.0]), 0.0), (np.array([0.0, 1.0]), 0.0), (np.zeros(2), 9.81)]
    for torque, g in cases:
        model = two_link_arm(m1=m1, m2=m2, L1=L1, L2=L2, gravity=g)
        theta_dd = joint_angle_accelerations(theta, rest, torque, m1, m2, L1, L2, g)
        q, y, qdd_expected = natural_coordinates(theta, rest, theta_dd, L1, L2)
        qdd, _ = model.accelerations(q, y, torque)
        np.testing.assert_allclose(qdd, qdd_expected, rtol=0, atol=RTOL * np.max(np.abs(qdd_expected)))


def test_accelerations_satisfy_the_constraints_at_acceleration_level():
    """``Phi_q qdd + Phi_q' y = 0`` for a consistent state."""
    model = two_link_arm(m1=0.5, m2=0.15, L1=0.3, L2=0.55, gravity=9.81)
    rng = np.random.default_rng(7)
    for theta, theta_d, torque in random_cases(rng, 10):
        q, y, _ = natural_coordinates(theta, theta_d, np.zeros(2), 0.3, 0.55)
        qdd, _ = model.accelerations(q, y, torque)
        acc_constraint = model.constraint_jacobian(q) @ qdd + model.constraint_velocity_term(q, y)
        assert np.max(np.abs(acc_constraint)) < 1e-12 * (1 + np.max(np.abs(qdd)))
