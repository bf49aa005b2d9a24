"""Spatial systems in natural coordinates, built with :class:`dynamics.spatial.SpatialSystem`.

:func:`delta` is a Delta parallel robot (Clavel's design) with the lumped
forearms of Codourey (1998); :func:`spatial_arm` the first three joints of an
anthropomorphic serial arm.  Their registry entries are in
:data:`dynamics.systems.SYSTEMS`.  Encoders (:mod:`dynamics.joints`) read
planar joints only, so both have ``joints = ()``.

References
----------
R. Clavel, "Delta, a fast robot with parallel geometry", 18th Int. Symp. on
Industrial Robots, 1988.
A. Codourey, "Dynamic modeling of parallel robots for computed-torque
control implementation", Int. J. Robotics Research 17(12), 1998, 1325-1336.
"""

from __future__ import annotations

import numpy as np

from .builder import check_parameters as _check
from .errors import ParameterError
from .spatial import SpatialSystem
from .spatial_terms import cross


def delta_directions(k):
    """Radial unit vector ``e_k`` (3,) of arm k (at ``2 pi k / 3`` from x) and its actuator axis ``t_k = z x e_k``."""
    phi = 2 * np.pi * k / 3
    return np.array([np.cos(phi), np.sin(phi), 0.0]), np.array([-np.sin(phi), np.cos(phi), 0.0])


def delta(
    base=0.2,
    platform=0.045,
    upper=0.35,
    lower=0.8,
    m_upper=0.6,
    m_elbow=0.05,
    m_lower=0.2,
    m_platform=0.3,
    forearm_split=0.5,
    gravity=9.81,
):
    """A Delta robot: three base-mounted revolute actuators, parallelogram forearms, a translating platform.

    Actuator k sits at ``A_k = base * e_k`` (z = 0, ``e_k`` at 0, 120, 240
    degrees) and turns about the horizontal axis ``t_k = z x e_k``; its
    upper arm (a homogeneous bar ``A_k -> E_k``, length ``upper``, mass
    ``m_upper``) moves in the vertical plane through ``e_k``.  Each
    parallelogram forearm (rods of length ``lower``) keeps the platform's
    orientation, so the platform translates and its joint for arm k stays at
    ``P + platform * e_k``: ``|E_k - P - platform e_k| = lower``.  Codourey's
    (1998) lumping: the forearm's rotational inertia is neglected and its mass
    ``m_lower`` (both rods) split, ``forearm_split`` at the elbow (point mass,
    with the elbow joint's ``m_elbow``) and the rest at the platform (point
    mass with ``m_platform``).  Gravity along -z: the platform works below
    the base.

    ``q = [E_1, E_2, E_3, P]`` (m, x y z each; the base points A_k are
    fixed, in the model's ``fixed_points``), n = 12, m = 9 (per arm its
    length, its plane, its forearm), l = 3:
    ``u = [T1, T2, T3]`` (N m) about ``t_k``, positive lowering the arm.

    The dimensions are chosen at the scale of industrial pick-and-place
    Deltas (the ABB IRB 340 / 360 class: forearms of about 0.8 m, the work
    plane about 0.9 m below the base, where the standard 25/305/25 mm cycle
    fits at any heading), not copied from a data sheet; the masses are light
    carbon-fibre arms with a 0.3 kg platform and gripper.  Lengths in m,
    masses in kg.
    """
    _check(
        "delta",
        gravity,
        base=base,
        platform=platform,
        upper=upper,
        lower=lower,
        m_upper=m_upper,
        m_elbow=m_elbow,
        m_lower=m_lower,
        m_platform=m_platform,
    )
    if not 0 <= forearm_split <= 1:
        raise ParameterError("forearm_split", f"expected a fraction in [0, 1] for delta, got {forearm_split!r}")
    s = SpatialSystem("delta", gravity)
    A = [s.point(f"A{k + 1}", fixed=base * delta_directions(k)[0]) for k in range(3)]
    E = [s.point(f"E{k + 1}", mass=m_elbow + forearm_split * m_lower) for k in range(3)]
    P = s.point("platform", mass=m_platform + 3 * (1 - forearm_split) * m_lower)
    for k in range(3):
        e, t = delta_directions(k)
        s.bar(f"upper{k + 1}", A[k], E[k], upper, m_upper)
        s.revolute(s.axis(t), E[k] - A[k])
        s.distance(P + platform * e, E[k], lower, f"forearm{k + 1}")
        s.torque(f"T{k + 1}", s.axis(t), E[k] - A[k], upper)
    parameters = dict(base=base, platform=platform, upper=upper, lower=lower, m_upper=m_upper, m_elbow=m_elbow)
    parameters.update(m_lower=m_lower, m_platform=m_platform, forearm_split=forearm_split, gravity=gravity)
    return s.build(delta_reach(base, platform, upper, lower), parameters)


def delta_elbow_solution(points, k, base, platform, upper, lower):
    """Inverse kinematics of arm k: ``(K / rho, theta)`` for platform points ``points`` (T, 3).

    With ``p = P + platform e_k - A_k`` and the elbow at
    ``E - A = upper (cos theta e_k - sin theta z)``, the forearm's length
    gives ``rho cos(theta + alpha) = K``, ``K = (upper^2 + |p|^2 - lower^2) / (2 upper)``,
    ``rho = |(p . e_k, p_z)|``; a real solution needs ``|K| / rho <= 1``.
    ``theta`` (rad, below the horizontal) is the elbow-out solution.
    """
    e, _ = delta_directions(k)
    p = points + platform * e - base * e
    K = (upper**2 + np.sum(p * p, axis=-1) - lower**2) / (2 * upper)
    pe, pz = p @ e, p[..., 2]
    rho = np.hypot(pe, pz)
    ratio = np.abs(K) / rho
    alpha = np.arctan2(pz, pe)
    return ratio, -np.arccos(np.clip(K / rho, -1, 1)) - alpha


def delta_reach(base, platform, upper, lower, margin=0.02):
    """Workspace check of :func:`delta`: every arm's inverse kinematics real, ``|K| / rho <= 1 - margin``."""

    def reach(points):
        ratios = np.array([delta_elbow_solution(points, k, base, platform, upper, lower)[0] for k in range(3)])
        ok = np.all(ratios <= 1 - margin, axis=0) & (points[:, 2] < 0)

        def reason(k):
            if points[k, 2] >= 0:
                return "is not below the base (z < 0)"
            arm = int(np.argmax(ratios[:, k]))
            return (
                f"leaves arm {arm + 1}'s elbow without a real inverse-kinematics solution "
                f"(|K|/rho = {ratios[arm, k]:.4g}; reachable with a margin: <= {1 - margin:.4g})"
            )

        return ok, reason

    return reach


def spatial_arm(m1=1.5, m2=1.0, m3=0.6, m_end=0.25, L2=0.4, L3=0.35, turret_radius=0.08, gravity=9.81):
    """The first three joints of an anthropomorphic arm: base yaw, shoulder, elbow.

    The shoulder S sits at the origin on the vertical yaw axis z.  The
    turret (mass ``m1``, a solid cylinder of radius ``turret_radius`` and
    height ``2 turret_radius`` centred ``turret_radius`` below S) carries the
    horizontal shoulder axis ``w``; the upper arm S -> E (length ``L2``, mass
    ``m2``) and the forearm E -> end (``L3``, ``m3``) are homogeneous slender
    bars turning about ``w``, and ``m_end`` is a point mass at the end (wrist
    and payload).  ``q = [w, E, end]``, n = 9, m = 6 (S fixed, in
    the model's ``fixed_points``; ``|w| = 1``, ``w . z = 0``, two lengths, two bars perpendicular to w), l = 3:
    T1 about z (ground -> turret, linear in q), T2 about w (turret -> upper
    arm) and T3 about w (upper arm -> forearm), quadratic in q (``W``).

    The scale is a small arm like the seed's (0.4 m links): aluminium links
    of a few kg or less with their motors lumped in, 0.75 m of reach and a
    0.25 kg wrist and payload, so gravity needs about 7 N m at the shoulder
    held horizontal.  Lengths in m, masses in kg.
    """
    _check("spatial_arm", gravity, m1=m1, m2=m2, m3=m3, m_end=m_end, L2=L2, L3=L3, turret_radius=turret_radius)
    s = SpatialSystem("spatial_arm", gravity)
    S = s.point("shoulder", fixed=(0.0, 0.0, 0.0))
    w = s.unit_vector("w")
    E, end = s.point("elbow"), s.point("end", mass=m_end)
    z = s.axis((0.0, 0.0, 1.0))
    s.revolute(z, w)
    r, h = turret_radius, 2 * turret_radius
    inertia = m1 * np.diag([(3 * r**2 + h**2) / 12, (3 * r**2 + h**2) / 12, r**2 / 2])
    s.body("turret", S, [w, cross(z.const, w), z], np.eye(3), m1, [0.0, 0.0, -r], inertia)
    s.bar("upper_arm", S, E, L2, m2)
    s.bar("forearm", E, end, L3, m3)
    s.revolute(w, E - S, end - E)
    s.torque("T1", z, w, 1.0)
    s.torque("T2", w, E - S, L2, reaction=cross(z.const, w), reaction_length=1.0)
    s.torque("T3", w, end - E, L3, reaction=E - S, reaction_length=L2)
    parameters = dict(m1=m1, m2=m2, m3=m3, m_end=m_end, L2=L2, L3=L3, turret_radius=turret_radius, gravity=gravity)
    return s.build(arm_reach(L2, L3), parameters)


def arm_reach(L2, L3, margin=0.01):
    """Workspace check of :func:`spatial_arm`: the end within the shell ``(|L2 - L3|, L2 + L3)`` of the
    shoulder with a margin, and off the yaw axis (where the base yaw is singular)."""
    lo, hi, axis = abs(L2 - L3) + margin * (L2 + L3), (L2 + L3) * (1 - margin), margin * (L2 + L3)

    def reach(points):
        d, radial = np.linalg.norm(points, axis=1), np.hypot(points[:, 0], points[:, 1])
        ok = (d >= lo) & (d <= hi) & (radial >= axis)

        def reason(k):
            return (
                f"is {d[k]:.4g} m from the shoulder and {radial[k]:.4g} m from the yaw axis; reachable without "
                f"a singular configuration: ({lo:.4g}, {hi:.4g}) m from the shoulder, >= {axis:.4g} m off the axis"
            )

        return ok, reason

    return reach


def tracked_point_servo(model, path, point):
    """Servo rows ``G`` (3, n) on the x, y, z of ``point`` following a 3-D ``path``."""
    from .servo import LinearServo

    if point in model.fixed_points:
        raise ParameterError("point", f"{model.name}: {point!r} is fixed; expected a moving point to track")
    i = model.point_index[model.point_names.index(point)]
    G = np.zeros((3, model.n))
    G[:, i : i + 3] = np.eye(3)
    return LinearServo(G, path, ("s1", "s2", "s3"), path_axes=(0, 1, 2), reach_offset=(0.0, 0.0, 0.0))


def delta_servo(model, path):
    """The task of :func:`delta`: the platform point on ``path``."""
    return tracked_point_servo(model, path, "platform")


def arm_servo(model, path):
    """The task of :func:`spatial_arm`: the end point on ``path``."""
    return tracked_point_servo(model, path, "end")
