"""A builder of spatial systems in natural coordinates.

``q`` holds blocks of three coordinates: the points (x, y, z in m) and the
unit vectors (dimensionless) in the order they are added.  A body is an
origin point and up to three basis vectors (each linear in q: a difference
of points, a unit vector, a fixed axis, or the cross product of a fixed axis
with one of those) with its mass, centre of mass and inertia tensor; the
constant mass matrix is derived from them (:mod:`dynamics.spatial_terms`).
Constraints are dot products of such vectors: distances, perpendicularity;
the joints follow García de Jalón & Bayo (1994, ch. 3):

* spherical joint: the two bodies share a point (no constraint);
* revolute joint: they share a point and a unit vector (the axis); each
  body's other vectors keep their angle to it (:meth:`SpatialSystem.revolute`);
* universal joint: a shared point, an axis on each body, the two axes
  perpendicular (:meth:`SpatialSystem.universal`).

Fixed points are not coordinates of the model: :meth:`SpatialSystem.build`
substitutes their positions (the constraints' linear parts and constants
take them in, the mass matrix and gravity lose their rows), so a torque on a
body vector from a fixed point has a constant part ``e`` in its input
column; ``build(keep_fixed=True)`` keeps them as coordinates held by three
linear constraints each (as :class:`~dynamics.builder.PlanarSystem` does).
Gravity acts along -z.  A torque about a fixed axis gives an input column
linear in q; one about a moving joint axis a quadratic one (``W``).

Example: a pendulum hinged on a driven turntable::

    s = SpatialSystem("turntable", gravity=9.81)
    top, tip, w = s.point("top", fixed=(0, 0, 0)), s.point("tip"), s.unit_vector("w")
    z = s.axis((0, 0, 1))
    s.revolute(z, w)  # the hinge axis w stays horizontal
    s.body("table", top, [w, cross(z.const, w), z], np.eye(3), 2.0, (0, 0, 0), np.diag([0.01, 0.01, 0.02]))
    s.bar("rod", top, tip, length=0.5, mass=0.3)
    s.revolute(w, tip - top)  # the rod swings about w
    s.torque("T", z, w, 1.0)  # ground -> table
    model = s.build()  # q = [tip, w] (n = 6, m = 4): top is in model.fixed_points
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .model import NaturalCoordinateModel
from .spatial_terms import (
    Vec,
    body_gravity,
    body_mass,
    constant,
    coordinate,
    dot_constraint,
    second_moments,
    torque_tensors,
)


class SpatialSystem:
    """Collects points, unit vectors, bodies, constraints and torques; :meth:`build` makes the model.

    Parameters
    ----------
    name : str
    gravity : float
        Gravitational acceleration (m/s^2) along -z.
    """

    def __init__(self, name, gravity=9.81):
        if not np.isfinite(gravity):
            raise ParameterError("gravity", f"expected a finite number (m/s^2) for {name}, got {gravity!r}")
        self.name, self.gravity = name, float(gravity)
        self.blocks, self.points = [], []  # block names; (name, block) of the points
        self.bodies, self.point_masses, self.cons, self.torques = [], [], [], []
        self.fixed = {}  # name -> (block, position (3,)) of the fixed points

    def _block(self, name):
        if name in self.blocks:
            raise ParameterError("point", f"{name!r} defined twice in {self.name}")
        self.blocks.append(name)
        return len(self.blocks) - 1

    def point(self, name, fixed=None, mass=0.0):
        """A point (3 coordinates, m); ``fixed=(x, y, z)`` pins it; ``mass`` (kg) a point mass on it."""
        k = self._block(name)
        self.points.append((name, k))
        r = coordinate(k)
        if fixed is not None:
            fixed = _vector(f"{self.name}.{name}.fixed", fixed)
            self.fixed[name] = (k, fixed)
            for d in range(3):
                e = np.zeros(3)
                e[d] = 1.0
                self.cons.append(("fixed", r, constant(e), fixed[d]))
        if mass:
            self.point_masses.append((r, _positive(f"{self.name}.{name}.mass", mass)))
        return r

    def unit_vector(self, name):
        """A unit vector (3 coordinates) with its constraint ``|u|^2 = 1``."""
        u = coordinate(self._block(name))
        self.cons.append((f"|{name}|", u, u, 1.0))
        return u

    def axis(self, direction):
        """A fixed (ground) unit axis ``direction`` (3,), normalised."""
        a = _vector(f"{self.name}.axis", direction)
        norm = np.linalg.norm(a)
        if norm == 0:
            raise ParameterError(f"{self.name}.axis", "expected a non-zero direction")
        return constant(a / norm)

    def dot(self, a, b, value, label="dot"):
        """The constraint ``a . b = value`` between two vectors (m^2, or m, or 1)."""
        if not np.isfinite(value):
            raise ParameterError(f"{self.name}.{label}", f"expected a finite number, got {value!r}")
        if a.fixed and b.fixed:
            raise ParameterError(f"{self.name}.{label}", "a constraint between two fixed vectors constrains nothing")
        self.cons.append((label, a, b, float(value)))

    def distance(self, a, b, length, label="distance"):
        """The constraint ``|b - a| = length`` (m) between two points (or vectors)."""
        length = _positive(f"{self.name}.{label}", length)
        self.dot(b - a, b - a, length**2, label)

    def revolute(self, axis, *vectors):
        """A revolute joint about ``axis`` (fixed or a unit vector the bodies share): each body
        vector in ``vectors`` stays perpendicular to it."""
        for v in vectors:
            self.dot(axis, v, 0.0, "revolute")

    def universal(self, axis_1, axis_2):
        """A universal joint: the axes on the two bodies (sharing a point) stay perpendicular."""
        self.dot(axis_1, axis_2, 0.0, "universal")

    def body(self, name, origin, basis, frame, mass, com, inertia):
        """A rigid body ``r = r_origin + sum_k c_k basis_k``.

        Parameters
        ----------
        name : str
        origin : Vec
            A point of the system.
        basis : sequence of Vec, length k <= 3
            Body vectors linear in q (their rigidity is constrained
            separately: :meth:`distance`, :meth:`dot`).
        frame : array_like, shape (k, 3)
            Coordinates of the basis vectors in a body-fixed orthonormal frame.
        mass : float
            kg.
        com : array_like, shape (3,)
            Centre of mass relative to the origin, body frame (m).
        inertia : array_like, shape (3, 3)
            Inertia tensor about the centre of mass, body frame (kg m^2).
        """
        mass = _positive(f"{self.name}.{name}.mass", mass)
        frame = np.atleast_2d(np.asarray(frame, dtype=float))
        if frame.shape != (len(basis), 3) or not np.all(np.isfinite(frame)):
            raise ParameterError(f"{name}.frame", f"expected {len(basis)} rows of 3 finite numbers")
        c_bar, J = second_moments(name, frame, mass, com, inertia)
        self.bodies.append((origin, tuple(basis), mass, c_bar, J))

    def bar(self, name, a, b, length, mass):
        """A homogeneous slender bar from point a to point b, with its length constraint."""
        length, mass = _positive(f"{name}.length", length), _positive(f"{name}.mass", mass)
        self.distance(a, b, length, f"{name}.length")
        inertia = mass * length**2 / 12 * np.diag([0.0, 1.0, 1.0])
        self.body(name, a, [b - a], [[length, 0.0, 0.0]], mass, [length / 2, 0.0, 0.0], inertia)

    def torque(self, name, axis, vector, length, reaction=None, reaction_length=None):
        """An actuator torque (N m) about ``axis`` on a body, its reaction on another (None: ground).

        Parameters
        ----------
        axis : Vec
            A fixed axis (:meth:`axis`: H linear in q) or a unit vector the
            two bodies share (H quadratic in q).
        vector : Vec
            A vector of the driven body, perpendicular to ``axis`` with
            constant length ``length`` (m), both by the constraints.
        reaction, reaction_length : Vec, float
            The same for the reacting body; None for the ground.
        """
        if not (axis.fixed or (len(axis.terms) == 1 and axis.homogeneous)):
            raise ParameterError(f"{name}.axis", "expected a fixed axis or a coordinate unit vector")
        for what, v in (("vector", vector), ("reaction", reaction)):
            if v is not None and (v.fixed or not v.homogeneous):
                raise ParameterError(f"{name}.{what}", "expected a moving body vector linear in q")
        parts = [(vector, _positive(f"{name}.length", length), 1.0)]
        if reaction is not None:
            parts.append((reaction, _positive(f"{name}.reaction_length", reaction_length), -1.0))
        self.torques.append((name, axis, parts))

    def build(self, reach=None, parameters=None, keep_fixed=False):
        """The :class:`NaturalCoordinateModel` (dim = 3) of the system.

        Parameters
        ----------
        reach : callable or None
            The model's workspace check (:class:`NaturalCoordinateModel`).
        parameters : dict or None
        keep_fixed : bool
            Keep the fixed points as coordinates held by linear constraints
            (n and m three larger per fixed point); False: substitute them
            (:func:`eliminate_fixed`), the model's ``fixed_points``.
        """
        n = 3 * len(self.blocks)
        if not self.torques:
            raise ParameterError("torque", f"{self.name} has no actuator; add one with torque()")
        fixed_blocks = set() if keep_fixed else {k for k, _ in self.fixed.values()}
        M, Q = self._mass_and_gravity(n, fixed_blocks)
        E, W = np.zeros((len(self.torques), n, n)), np.zeros((len(self.torques), n, n, n))
        for j, (_, axis, parts) in enumerate(self.torques):
            for v, length, sign in parts:
                Ej, Wj = torque_tensors(n, axis, v, length)
                E[j] += sign * Ej
                W[j] += sign * Wj
        kept = [con for con in self.cons if keep_fixed or con[0] != "fixed"]
        cons = [dot_constraint(n, a, b, value) for _, a, b, value in kept]
        A, b, c = (np.array([con[k] for con in cons]) for k in range(3))
        tensors = dict(mass=M, A=A, b=b, c=c, E=E, gravity_force=Q, W=W, e=None)
        point_index = tuple(3 * k for _, k in self.points)
        fixed_points = {}
        if not keep_fixed and self.fixed:
            q_f = np.zeros(n)
            for k, value in self.fixed.values():
                q_f[3 * k : 3 * k + 3] = value
            free = np.array([i for i in range(n) if i // 3 not in fixed_blocks])
            tensors = eliminate_fixed(self.name, tensors, free, q_f)
            new = {int(i): k for k, i in enumerate(free)}
            point_index = tuple(new.get(i) for i in point_index)
            fixed_points = {name: value.copy() for name, (_, value) in self.fixed.items()}
        W, e = tensors.pop("W"), tensors.pop("e")
        return NaturalCoordinateModel(
            **tensors,
            input_names=tuple(t[0] for t in self.torques),
            point_names=tuple(name for name, _ in self.points),
            reach=reach,
            name=self.name,
            parameters=dict(parameters or {}),
            W=W if np.any(W) else None,
            dim=3,
            point_index=point_index,
            e=e if e is not None and np.any(e) else None,
            fixed_points=fixed_points,
        )

    def _mass_and_gravity(self, n, fixed_blocks):
        """``M`` (n, n) and ``Q`` (n,) of the bodies and point masses; an error for a coordinate block
        outside ``fixed_blocks`` without mass."""
        M, Q = np.zeros((n, n)), np.zeros(n)
        for origin, basis, mass, c_bar, J in self.bodies:
            M += body_mass(n, origin, basis, mass, c_bar, J)
            Q += body_gravity(n, origin, basis, mass, c_bar, self.gravity)
        for r, mass in self.point_masses:
            M += body_mass(n, r, (), mass, np.zeros(0), np.zeros((0, 0)))
            Q += body_gravity(n, r, (), mass, (), self.gravity)
        massless = [
            name
            for k, name in enumerate(self.blocks)
            if k not in fixed_blocks and not np.any(M[3 * k : 3 * k + 3, 3 * k : 3 * k + 3])
        ]
        if massless:
            raise ParameterError("mass", f"{self.name}: {massless} belong to no body with mass; M would be singular")
        return M, Q


def eliminate_fixed(name, tensors, free, q_f, tol=1e-12):
    """The model tensors in the free coordinates ``q = q_full[free]`` with ``q_full = S q + q_f``.

    Parameters
    ----------
    name : str
        The system, for the errors.
    tensors : dict
        ``mass`` (N, N), ``A`` (m, N, N), ``b`` (m, N), ``c`` (m,), ``E``
        (l, N, N), ``gravity_force`` (N,), ``W`` (l, N, N, N), in all N
        coordinates (``e`` is ignored: zero).
    free : ndarray of int, shape (n,)
        The coordinates kept, increasing.
    q_f : ndarray, shape (N,)
        The fixed coordinates' values (m), zero at the free ones.
    tol : float
        A constraint left constant must hold to this (|c|, in its units).

    Returns
    -------
    dict
        The same keys with n in place of N, and ``e`` (l, n): with
        ``phi_k = 1/2 q^T A_k q + (b_k + A_k q_f)^T q + phi_k(q_f)`` and
        ``H[i, j] = (E_j q_f + q_f^T W_j q_f)_i + ((E_j + 2 q_f^T W_j) q)_i
        + q^T W_ji q`` at the free rows and columns (``W`` symmetric in its
        last two axes).  The velocities of the fixed coordinates are zero,
        so ``M`` and ``Q`` lose their rows and columns; constraints that
        became constant are dropped (an error if they do not hold).
    """
    M, A, b, c = tensors["mass"], tensors["A"], tensors["b"], tensors["c"]
    E, Q, W = tensors["E"], tensors["gravity_force"], tensors["W"]
    f, ff = np.ix_(free, free), (slice(None), *np.ix_(free, free))
    A_r, b_r = A[ff], (b + A @ q_f)[:, free]
    c_r = 0.5 * np.einsum("kij,i,j->k", A, q_f, q_f) + b @ q_f + c
    constant = ~(np.any(A_r != 0, axis=(1, 2)) | np.any(b_r != 0, axis=1))
    if np.any(np.abs(c_r[constant]) > tol):
        k = int(np.flatnonzero(constant & (np.abs(c_r) > tol))[0])
        raise ParameterError("constraint", f"{name}: constraint {k} between fixed points fails by {c_r[k]:.3g}")
    keep = ~constant
    Wq = np.einsum("jiab,a->jib", W, q_f)
    return dict(
        mass=M[f],
        A=A_r[keep],
        b=b_r[keep],
        c=c_r[keep],
        E=(E + 2.0 * Wq)[ff],
        gravity_force=Q[free],
        W=W[(slice(None), *np.ix_(free, free, free))],
        e=(E @ q_f + Wq @ q_f)[:, free],
    )


def _positive(field, value):
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(field, f"expected a positive number, got {value!r}")
    return float(value)


def _vector(field, value):
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(field, f"expected 3 finite numbers, got {value!r}")
    return a


__all__ = ["SpatialSystem", "Vec", "eliminate_fixed"]
