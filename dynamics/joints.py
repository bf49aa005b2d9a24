"""Joint angles of planar systems in natural coordinates, and the coordinates from measured angles.

A revolute joint turns a bar ``a -> b`` relative to the ground (absolute
angle ``theta = atan2(u_y, u_x)``, ``u = r_b - r_a``) or relative to a
reaction bar ``ra -> rb`` (``theta = atan2(v x u, v . u)``, ``v = r_rb - r_ra``).
An encoder reads such an angle.  Given measured angles, the natural
coordinates are the solution of

    phi(q) = 0                                   (m geometric constraints)
    rho_j(q, theta_j) = 0                         (one per measured joint)

with ``rho_j = u_x sin(theta) - u_y cos(theta)`` (absolute: linear in q) or
``rho_j = (v x u) cos(theta) - (v . u) sin(theta) = v^T K(theta) u``
(relative: quadratic in q), solved by Newton from a nearby configuration
(:func:`coordinates_from_angles`).  ``rho_j = 0`` also holds at
``theta + pi``; the solution's angles are checked against the measured ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MeasurementError, ParameterError
from .tolerances import ANGLE_TOL, RECONSTRUCTION_ITER, RECONSTRUCTION_TOL

#: Why a reconstruction failed (:func:`reconstruction_message`; the compiled loop's codes too).
SINGULAR, NOT_CONVERGED, HALF_TURN = 1, 2, 3


@dataclass(frozen=True)
class Joint:
    """A revolute joint a sensor may read.

    Attributes
    ----------
    name : str
    bar : tuple of int
        Points ``(a, b)`` of the bar the joint turns.
    reaction : tuple of int or None
        Points ``(ra, rb)`` of the bar it turns against; None for the ground.
    actuated : bool
        A torque acts on it (its encoder is the actuator's).
    measured : bool
        An encoder reads it (every actuated joint; passive ones where the
        system declares one).
    """

    name: str
    bar: tuple
    reaction: tuple | None = None
    actuated: bool = True
    measured: bool = True


def _vectors(joint, q):
    a, b = joint.bar
    u = q[2 * b : 2 * b + 2] - q[2 * a : 2 * a + 2]
    if joint.reaction is None:
        return u, None
    ra, rb = joint.reaction
    return u, q[2 * rb : 2 * rb + 2] - q[2 * ra : 2 * ra + 2]


def joint_angles(joints, q):
    """Angles (rad) of ``joints`` at ``q`` (n,), absolute in ``(-pi, pi]``, relative likewise."""
    out = np.empty(len(joints))
    for j, joint in enumerate(joints):
        u, v = _vectors(joint, q)
        if v is None:
            out[j] = np.arctan2(u[1], u[0])
        else:
            out[j] = np.arctan2(v[0] * u[1] - v[1] * u[0], v[0] * u[0] + v[1] * u[1])
    return out


def angle_residuals(joints, q, theta):
    """``rho_j(q, theta_j)`` (m or m^2) and their Jacobian (J, n) (module text)."""
    n = q.size
    R, J = np.empty(len(joints)), np.zeros((len(joints), n))
    for j, joint in enumerate(joints):
        s, c = np.sin(theta[j]), np.cos(theta[j])
        u, v = _vectors(joint, q)
        a, b = joint.bar
        if v is None:
            R[j] = u[0] * s - u[1] * c
            du = np.array([s, -c])
            dv = None
        else:
            K = np.array([[-s, c], [-c, -s]])
            R[j] = v @ K @ u
            du, dv = K.T @ v, K @ u
        J[j, 2 * b : 2 * b + 2] += du
        J[j, 2 * a : 2 * a + 2] -= du
        if dv is not None:
            ra, rb = joint.reaction
            J[j, 2 * rb : 2 * rb + 2] += dv
            J[j, 2 * ra : 2 * ra + 2] -= dv
    return R, J


class ReconstructionError(MeasurementError):
    """The measured angles give no configuration near the guess (outside the workspace, or a singular one)."""


def coordinates_from_angles(model, joints, theta, q_guess):
    """The natural coordinates whose measured joints have the angles ``theta``.

    Parameters
    ----------
    model : NaturalCoordinateModel
        Gives ``phi`` and ``Phi_q``.
    joints : sequence of Joint
        The measured joints; ``model.m + len(joints)`` must be ``model.n``.
    theta : ndarray (J,)
        Measured angles (rad).
    q_guess : ndarray (n,)
        A nearby configuration (m): the last reconstruction.

    Returns
    -------
    ndarray (n,)

    Raises
    ------
    ReconstructionError
        If Newton does not converge, or converges to the configuration of
        ``theta + pi`` (the measurement left the workspace).
    """
    q = np.array(q_guess, dtype=float)
    for _ in range(RECONSTRUCTION_ITER):
        R, J = angle_residuals(joints, q, theta)
        F = np.concatenate([model.constraints(q), R])
        if np.max(np.abs(F)) < RECONSTRUCTION_TOL:
            break
        Jac = np.vstack([model.constraint_jacobian(q), J])
        try:
            q = q - np.linalg.solve(Jac, F)
        except np.linalg.LinAlgError:
            raise ReconstructionError(reconstruction_message(SINGULAR, theta)) from None
    else:
        raise ReconstructionError(reconstruction_message(NOT_CONVERGED, theta))
    miss = np.abs(np.angle(np.exp(1j * (joint_angles(joints, q) - theta))))
    if not np.all(miss < ANGLE_TOL):
        raise ReconstructionError(reconstruction_message(HALF_TURN, theta))
    return q


def reconstruction_message(reason, theta):
    """The text of a failed reconstruction: ``reason`` one of SINGULAR, NOT_CONVERGED, HALF_TURN; ``theta`` (J,) rad."""
    if reason == SINGULAR:
        return f"singular configuration reconstructing angles {theta}"
    why = (
        f"Newton did not converge in {RECONSTRUCTION_ITER} iterations"
        if reason == NOT_CONVERGED
        else "a jump of half a turn, or out of the workspace"
    )
    return f"the measured angles {np.round(theta, 6)} rad give no configuration near the last one ({why})"


def check_measurable(model, joints):
    """Raise :class:`ParameterError` unless the measured joints fix the configuration (``m + J == n``)."""
    if model.m + len(joints) != model.n:
        names = [j.name for j in joints]
        raise ParameterError(
            "measurement",
            f"{model.name}: the encoders {names} and {model.m} constraints give {model.m + len(joints)} equations "
            f"for {model.n} coordinates; the system must declare n - m = {model.n - model.m} measured joints",
        )
