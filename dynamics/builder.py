"""A builder of planar systems in natural coordinates.

Points carry the coordinates ``q = [x_0, y_0, x_1, y_1, ...]``; homogeneous
bars join two points (a bar adds its mass matrix and one length constraint);
a point may be fixed to the ground (two linear constraints) or carry a
point mass.  Two bars that share a point are joined by a revolute joint;
``torque`` puts an actuator on such a joint (relative: on the bar, with its
reaction on the other bar) or between the ground and a bar (absolute).
Joints without a ``torque`` are passive.

Example: the seed's two-link arm::

    arm = PlanarSystem("two_link")
    base, elbow, end = arm.point("base", fixed=(0, 0)), arm.point("elbow"), arm.point("end")
    bar1 = arm.bar(base, elbow, length=0.4, mass=0.2)
    bar2 = arm.bar(elbow, end, length=0.4, mass=0.2)
    arm.torque("T1", bar1)                 # ground -> bar 1
    arm.torque("T2", bar2, reaction=bar1)  # bar 1 -> bar 2
    model = arm.build()
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .joints import Joint
from .model import NaturalCoordinateModel, bar_mass, bar_torque_tensor, fixed_coordinate_constraint, length_constraint


class PlanarSystem:
    """Collects points, bars and actuators; :meth:`build` makes the model.

    Parameters
    ----------
    name : str
    gravity : float
        Gravitational acceleration (m/s^2) along -y; 0 for a horizontal plane.
    """

    def __init__(self, name, gravity=0.0):
        if not np.isfinite(gravity):
            raise ParameterError("gravity", f"expected a finite number (m/s^2) for {name}, got {gravity!r}")
        self.name, self.gravity = name, float(gravity)
        self.points, self.fixed, self.point_masses = [], {}, {}
        self.bars, self.torques, self.encoders = [], [], []

    def point(self, name, fixed=None, mass=0.0):
        """Add a point; ``fixed=(x, y)`` (m) pins it to the ground; ``mass`` (kg)."""
        if name in self.points:
            raise ParameterError("point", f"{name!r} defined twice in {self.name}")
        self.points.append(name)
        k = len(self.points) - 1
        if fixed is not None:
            self.fixed[k] = tuple(float(v) for v in fixed)
        if mass:
            self.point_masses[k] = _positive(f"{self.name}.{name}.mass", mass)
        return k

    def bar(self, a, b, length, mass):
        """Add a homogeneous bar from point a to point b; returns its index."""
        length = _positive(f"{self.name}.bar[{len(self.bars)}].length", length)
        mass = _positive(f"{self.name}.bar[{len(self.bars)}].mass", mass)
        self.bars.append((a, b, length, mass))
        return len(self.bars) - 1

    def torque(self, name, bar, reaction=None):
        """Actuate the joint of ``bar``: torque on it, reaction on bar ``reaction`` (None: ground)."""
        if reaction is not None and not set(self.bars[bar][:2]) & set(self.bars[reaction][:2]):
            raise ParameterError("torque", f"{name!r} of {self.name}: bars {bar} and {reaction} share no joint")
        self.torques.append((name, bar, reaction))

    def encoder(self, name, bar, reaction=None):
        """Declare an encoder on a passive joint of ``bar`` (against bar ``reaction``; None: ground).

        Actuated joints carry their encoder already (:meth:`torque`); a
        passive joint is measured only where declared here.
        """
        if reaction is not None and not set(self.bars[bar][:2]) & set(self.bars[reaction][:2]):
            raise ParameterError("encoder", f"{name!r} of {self.name}: bars {bar} and {reaction} share no joint")
        self.encoders.append((name, bar, reaction))

    def joints(self):
        """The :class:`~dynamics.joints.Joint` s an encoder reads: the actuated ones, then the declared passive ones."""
        out = []
        for kind, entries in ((True, self.torques), (False, self.encoders)):
            for name, bar, reaction in entries:
                ref = None if reaction is None else tuple(self.bars[reaction][:2])
                out.append(Joint(name, tuple(self.bars[bar][:2]), ref, actuated=kind, measured=True))
        return tuple(out)

    def build(self, reach=None, parameters=None):
        """The :class:`NaturalCoordinateModel` of the system.

        ``reach(points) -> (ok, reason)`` is the workspace check (see
        :class:`NaturalCoordinateModel`).
        """
        n = 2 * len(self.points)
        M = np.zeros((n, n))
        Q = np.zeros(n)
        cons = []
        for k, (x, y) in self.fixed.items():
            cons += [fixed_coordinate_constraint(n, 2 * k, x), fixed_coordinate_constraint(n, 2 * k + 1, y)]
        for a, b, length, mass in self.bars:
            M += bar_mass(n, a, b, mass)
            cons.append(length_constraint(n, a, b, length))
            Q[[2 * a + 1, 2 * b + 1]] -= mass * self.gravity / 2
        for k, mass in self.point_masses.items():
            M[2 * k, 2 * k] += mass
            M[2 * k + 1, 2 * k + 1] += mass
            Q[2 * k + 1] -= mass * self.gravity
        E = []
        for _name, bar, reaction in self.torques:
            a, b, length, _ = self.bars[bar]
            Ej = bar_torque_tensor(n, a, b, length)
            if reaction is not None:
                ra, rb, rlength, _ = self.bars[reaction]
                Ej = Ej - bar_torque_tensor(n, ra, rb, rlength)
            E.append(Ej)
        if not E:
            raise ParameterError("torque", f"{self.name} has no actuator; add one with torque()")
        return NaturalCoordinateModel(
            mass=M,
            A=np.array([c[0] for c in cons]),
            b=np.array([c[1] for c in cons]),
            c=np.array([c[2] for c in cons]),
            E=np.array(E),
            gravity_force=Q,
            input_names=tuple(t[0] for t in self.torques),
            point_names=tuple(self.points),
            joints=self.joints(),
            reach=reach,
            name=self.name,
            parameters=dict(parameters or {}),
        )


def _positive(field, value):
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(field, f"expected a positive number, got {value!r}")
    return float(value)


def check_parameters(system, gravity, **positive):
    """Name a system's bad parameter before the builder sees it: each of ``positive`` > 0, ``gravity`` finite."""
    for name, value in positive.items():
        if not (np.isfinite(value) and value > 0):
            raise ParameterError(name, f"expected a positive number for {system}, got {value!r}")
    if not np.isfinite(gravity):
        raise ParameterError("gravity", f"expected a finite number (m/s^2) for {system}, got {gravity!r}")


def annulus_reach(center, r_min, r_max, margin=1e-3, what="the base"):
    """Workspace check: points within ``(r_min, r_max)`` of ``center`` with a margin.

    Returns ``reach(points) -> (ok, reason)`` for :class:`NaturalCoordinateModel`.
    """
    lo, hi = r_min + margin * r_max, r_max * (1 - margin)

    def reach(points):
        d = np.hypot(points[:, 0] - center[0], points[:, 1] - center[1])
        ok = (d <= hi) & (d >= lo)

        def reason(k):
            return f"is {d[k]:.4g} m from {what}; reachable without a singular configuration: ({lo:.4g}, {hi:.4g}) m"

        return ok, reason

    return reach


def all_of(*checks):
    """A workspace check passing where every one of ``checks`` passes."""

    def reach(points):
        results = [c(points) for c in checks]
        ok = np.logical_and.reduce([r[0] for r in results])

        def reason(k):
            return "; ".join(r[1](k) for r in results if not r[0][k])

        return ok, reason

    return reach
