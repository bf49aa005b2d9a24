"""The systems studies can name, built with :class:`dynamics.builder.PlanarSystem`.

Each entry gives the model factory with its default parameters, the servo
constraints of its task (a :class:`~dynamics.servo.LinearServo` on a path),
and a rough configuration from which :func:`assemble` finds a consistent
initial state.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, replace

import numpy as np

from .builder import PlanarSystem, all_of, annulus_reach
from .builder import check_parameters as _check
from .errors import ParameterError, UnknownNameError
from .servo import LinearServo, PointTracking, bar_orientation_row, point_rows
from .spatial_systems import arm_servo, delta, delta_servo, spatial_arm


def two_link_arm(m1=0.2, m2=0.2, L1=0.4, L2=0.4, gravity=0.0):
    """The seed's two-link arm (seed eq. 8) in natural coordinates.

    ``q = [x1, y1, x2, y2, x3, y3]`` (m): base joint, elbow, end point.
    Inputs ``u = [T1, T2]`` (N m): T1 between ground and bar 1, T2 between
    bar 1 and bar 2 (on bar 2, reaction on bar 1).

    Parameters
    ----------
    m1, m2 : float
        Bar masses (kg).
    L1, L2 : float
        Bar lengths (m).
    gravity : float
        Gravitational acceleration (m/s^2) along -y; 0 for a horizontal arm.
    """
    _check("two_link", gravity, m1=m1, m2=m2, L1=L1, L2=L2)
    arm = PlanarSystem("two_link", gravity)
    base, elbow, end = arm.point("base", fixed=(0.0, 0.0)), arm.point("elbow"), arm.point("end")
    bar1 = arm.bar(base, elbow, length=L1, mass=m1)
    bar2 = arm.bar(elbow, end, length=L2, mass=m2)
    arm.torque("T1", bar1)
    arm.torque("T2", bar2, reaction=bar1)
    reach = annulus_reach((0.0, 0.0), abs(L1 - L2), L1 + L2)
    return arm.build(reach, dict(m1=m1, m2=m2, L1=L1, L2=L2, gravity=gravity))


def passive_elbow(m1=0.2, m2=0.2, L1=0.4, L2=0.4, gravity=9.81):
    """The two-link arm with a passive elbow in a vertical plane (l = 1 < n - m = 2).

    Only T1 (ground -> bar 1) acts; one output, the elbow's x, can be
    prescribed; the second bar's swing is the internal dynamics.
    """
    _check("passive_elbow", gravity, m1=m1, m2=m2, L1=L1, L2=L2)
    arm = PlanarSystem("passive_elbow", gravity)
    base, elbow, end = arm.point("base", fixed=(0.0, 0.0)), arm.point("elbow"), arm.point("end")
    bar1 = arm.bar(base, elbow, length=L1, mass=m1)
    bar2 = arm.bar(elbow, end, length=L2, mass=m2)
    arm.torque("T1", bar1)
    arm.encoder("elbow", bar2, reaction=bar1)  # a passive joint with an encoder: n - m = 2 angles fix q

    def reach(points, margin=1e-3):
        ok = np.abs(points[:, 0]) <= L1 * (1 - margin)

        def reason(k):
            return f"puts the elbow at x = {points[k, 0]:.4g} m; bar 1 reaches |x| < {L1 * (1 - margin):.4g} m"

        return ok, reason

    return arm.build(reach, dict(m1=m1, m2=m2, L1=L1, L2=L2, gravity=gravity))


def three_link_arm(m1=0.2, m2=0.15, m3=0.1, L1=0.4, L2=0.3, L3=0.15, end_angle=-np.pi / 2, gravity=0.0):
    """A planar three-link arm, three actuated joints (T1 absolute, T2, T3 relative).

    The task prescribes the end point and the orientation ``end_angle`` (rad)
    of the last bar, so the wrist must stay within the reach of bars 1-2.
    """
    _check("three_link", gravity, m1=m1, m2=m2, m3=m3, L1=L1, L2=L2, L3=L3)
    arm = PlanarSystem("three_link", gravity)
    p = [arm.point("base", fixed=(0.0, 0.0)), arm.point("elbow"), arm.point("wrist"), arm.point("end")]
    bars = [arm.bar(p[k], p[k + 1], length=L, mass=m) for k, (L, m) in enumerate([(L1, m1), (L2, m2), (L3, m3)])]
    arm.torque("T1", bars[0])
    arm.torque("T2", bars[1], reaction=bars[0])
    arm.torque("T3", bars[2], reaction=bars[1])
    reach = annulus_reach((0.0, 0.0), abs(L1 - L2), L1 + L2, what="the base (wrist)")
    return arm.build(reach, dict(m1=m1, m2=m2, m3=m3, L1=L1, L2=L2, L3=L3, end_angle=end_angle, gravity=gravity))


def five_bar(base=0.2, L1=0.25, L2=0.35, m1=0.2, m2=0.2, gravity=0.0):
    """A planar five-bar parallel manipulator: a closed kinematic chain.

    Base joints A = (-base/2, 0) and B = (base/2, 0) drive the proximal bars
    A-C and B-D (torques T1, T2 from the ground); the distal bars C-E and
    D-E meet at the end point E, and that shared point closes the loop.
    n = 10, m = 8 (4 fixed coordinates, 4 lengths), l = 2.
    """
    _check("five_bar", gravity, base=base, L1=L1, L2=L2, m1=m1, m2=m2)
    fb = PlanarSystem("five_bar", gravity)
    A, B = fb.point("A", fixed=(-base / 2, 0.0)), fb.point("B", fixed=(base / 2, 0.0))
    C, D, E = fb.point("C"), fb.point("D"), fb.point("end")
    prox1, prox2 = fb.bar(A, C, L1, m1), fb.bar(B, D, L1, m1)
    fb.bar(C, E, L2, m2)
    fb.bar(D, E, L2, m2)
    fb.torque("T1", prox1)
    fb.torque("T2", prox2)
    reach = all_of(
        annulus_reach((-base / 2, 0.0), abs(L1 - L2), L1 + L2, what="base joint A"),
        annulus_reach((base / 2, 0.0), abs(L1 - L2), L1 + L2, what="base joint B"),
    )
    return fb.build(reach, dict(base=base, L1=L1, L2=L2, m1=m1, m2=m2, gravity=gravity))


def rotated_two_link(m1=0.2, m2=0.2, L1=0.4, L2=0.4, gravity=0.0, rotation=45.0):
    """The seed's two-link arm whose task rows are rotated by ``rotation`` (degrees).

    The same model as :func:`two_link_arm` (its name included); the end-point
    error is expressed along axes rotated by ``rotation``:
    ``phi_s = R^T (r_end - r_d)``.  Classical CTC is unchanged, but the
    commanded task acceleration of a path along x is oblique to both servo
    rows, which is what tells row-keeping reductions from direction-keeping
    ones.
    """
    if not np.isfinite(rotation):
        raise ParameterError("rotation", f"expected a finite angle in degrees, got {rotation!r}")
    model = two_link_arm(m1, m2, L1, L2, gravity)
    return replace(model, parameters={**model.parameters, "rotation": float(rotation)})


def _end_point_servo(model, path):
    rotation = np.deg2rad(model.parameters.get("rotation", 0.0))
    return PointTracking(model.n, model.point_names.index("end"), path, rotation)


def _three_link_servo(model, path):
    n, theta, L3 = model.n, model.parameters["end_angle"], model.parameters["L3"]
    G = np.vstack([point_rows(n, 3), bar_orientation_row(n, 2, 3, theta)])
    return LinearServo(G, path, ("s1", "s2", "s3"), reach_offset=(-L3 * np.cos(theta), -L3 * np.sin(theta)))


def _elbow_x_servo(model, path):
    return LinearServo(point_rows(model.n, 1)[:1], path, ("s1",), path_axes=(0,))


@dataclass(frozen=True)
class SystemEntry:
    """A named system: factory (its keyword defaults are the system's), task servo, rough configuration."""

    name: str
    factory: object
    servo: object
    guess: tuple
    description: str

    @property
    def defaults(self):
        return {k: p.default for k, p in inspect.signature(self.factory).parameters.items()}

    def build(self, **params):
        unknown = sorted(set(params) - set(self.defaults))
        if unknown:
            raise ParameterError(
                unknown[0], f"{self.name} has no parameter(s) {unknown}; expected some of {sorted(self.defaults)}"
            )
        return self.factory(**{**self.defaults, **params})


SYSTEMS = {
    "two_link": SystemEntry(
        "two_link",
        two_link_arm,
        _end_point_servo,
        (0, 0, -0.34, -0.22, -0.19, -0.59),
        "the seed's two-link arm in natural coordinates (n=6, m=4, l=2); task: end point",
    ),
    "two_link_rotated": SystemEntry(
        "two_link_rotated",
        rotated_two_link,
        _end_point_servo,
        (0, 0, -0.34, -0.22, -0.19, -0.59),
        "the seed's two-link arm, task rows rotated by `rotation` degrees (n=6, m=4, l=2); task: end point",
    ),
    "five_bar": SystemEntry(
        "five_bar",
        five_bar,
        _end_point_servo,
        (-0.1, 0, 0.1, 0, -0.3, 0.14, 0.2, 0.22, -0.09, 0.41),
        "five-bar parallel manipulator, closed chain (n=10, m=8, l=2); task: end point",
    ),
    "three_link": SystemEntry(
        "three_link",
        three_link_arm,
        _three_link_servo,
        (0, 0, -0.35, -0.2, -0.2, -0.45, -0.2, -0.6),
        "three-link arm (n=8, m=5, l=3); task: end point and last bar's orientation",
    ),
    "passive_elbow": SystemEntry(
        "passive_elbow",
        passive_elbow,
        _elbow_x_servo,
        (0, 0, -0.1, -0.39, -0.1, -0.79),
        "two-link arm with a passive elbow in a vertical plane (n=6, m=4, l=1 < n-m=2); task: elbow x",
    ),
    "delta": SystemEntry(
        "delta",
        delta,
        delta_servo,
        # elbows out, the platform at (0, 0, -0.9) m
        (0.47, 0, -0.222, -0.235, 0.407, -0.222, -0.235, -0.407, -0.222) + (0, 0, -0.9),
        "Delta robot, spatial, lumped parallelogram forearms (n=12, m=9, l=3); task: platform point x, y, z",
    ),
    "spatial_arm": SystemEntry(
        "spatial_arm",
        spatial_arm,
        arm_servo,
        # yaw 0 (w along y), shoulder 0.3 rad above the horizontal, elbow bent 1.2 rad down
        (0, 1, 0, 0.382, 0, 0.118, 0.6, 0, -0.156),
        "spatial serial arm, base yaw, shoulder, elbow, gravity (n=9, m=6, l=3); task: end point x, y, z",
    ),
}


def get_system(name):
    """Look up a system by name; the error lists the available ones."""
    try:
        return SYSTEMS[name]
    except KeyError:
        raise UnknownNameError(f"unknown system {name!r}; available: {sorted(SYSTEMS)}") from None


def assemble(model, servo, guess, offset, t=0.0, tol=1e-13, max_iter=50):
    """A consistent configuration near ``guess`` with servo errors ``offset`` at ``t``.

    Gauss-Newton on ``[phi(q); phi_s(q, t) - offset] = 0`` with minimum-norm
    steps (so it also works for underactuated systems, n > m + l).

    Parameters
    ----------
    guess : array (n,)
        Rough configuration (m), selecting the assembly mode (elbow side).
    offset : array (l,)
        Required servo errors at ``t`` (m).

    Returns
    -------
    q : ndarray, shape (n,)
    """
    q = np.asarray(guess, dtype=float).copy()
    offset = np.asarray(offset, dtype=float)
    if offset.shape != (servo.l,):
        raise ParameterError("offset", f"expected {servo.l} numbers (m), got {offset.size}")
    for _ in range(max_iter):
        F = np.concatenate([model.constraints(q), servo.value(q, t) - offset])
        if np.max(np.abs(F)) < tol:
            return q
        J = np.vstack([model.constraint_jacobian(q), servo.jacobian(q, t)])
        q = q - np.linalg.lstsq(J, F, rcond=None)[0]
    raise ParameterError("offset", f"could not assemble {model.name} at the path start with offset {offset.tolist()} m")
