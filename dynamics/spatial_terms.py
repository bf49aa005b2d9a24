"""Closed-form terms of spatial systems in natural coordinates (:mod:`dynamics.spatial`).

Every vector of a spatial system is affine in ``q``: ``v = L q + d`` with
``L`` (3, n) and ``d`` (3,) -- a point ``r_i`` (``L`` selects its three
coordinates), a coordinate unit vector ``u``, a difference ``r_j - r_i``, a
fixed axis (``L = 0``) or the cross product ``a x w`` of a fixed vector ``a``
with one of those (``L = [a]_x L_w``).  From that form (García de Jalón &
Bayo, *Kinematic and Dynamic Simulation of Multibody Systems*, 1994,
ch. 3 and 5):

* a dot-product constraint ``a . b = value`` is the quadratic
  ``1/2 q^T A q + b^T q + c`` with ``A = La^T Lb + Lb^T La``;
* a body point ``r = r_i + X c`` (``X`` the body's basis vectors as
  columns, ``c`` constant local coordinates) moves with
  ``r' = (L_i + sum_k c_k L_k) q'``, so the mass matrix
  ``M = int rho (L_i + sum c_k L_k)^T (L_i + sum c_k L_k)`` is constant and
  needs only the mass, the first moments ``m c_bar`` and the second moments
  ``J = int rho c c^T`` (:func:`second_moments`);
* a torque ``tau`` about a unit axis ``a`` on a body vector ``v`` with
  ``v . a = 0`` and ``|v| = L`` (both by the constraints) does the
  generalized force ``tau L_v^T (a x v) / L^2``: for a virtual rotation
  ``dtheta`` of the body, ``dv = dtheta x v`` and
  ``(a x v) . (dtheta x v) / L^2 = dtheta . (v x (a x v)) / L^2 = a . dtheta``.
  A fixed ``a`` makes the column linear in ``q`` (:func:`torque_tensors`
  ``E``), a coordinate unit vector ``a`` quadratic (``W``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

#: Levi-Civita symbol: ``(a x b)_k = EPS[k, i, j] a_i b_j``.
EPS = np.zeros((3, 3, 3))
EPS[0, 1, 2] = EPS[1, 2, 0] = EPS[2, 0, 1] = 1.0
EPS[0, 2, 1] = EPS[2, 1, 0] = EPS[1, 0, 2] = -1.0


def skew(a):
    """Matrix (3, 3) of ``x -> a x x``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True, eq=False)
class Vec:
    """A vector affine in ``q``: ``sum_b T_b q[3b : 3b + 3] + const``.

    Attributes
    ----------
    terms : tuple of (int, ndarray (3, 3))
        Coordinate block ``b`` (a point or a unit vector) and its matrix.
    const : ndarray, shape (3,)
        Constant part (m, or dimensionless for a direction).
    """

    terms: tuple
    const: np.ndarray

    def __sub__(self, other):
        return Vec(self.terms + tuple((b, -T) for b, T in other.terms), self.const - other.const)

    def __add__(self, other):
        if isinstance(other, Vec):
            return Vec(self.terms + other.terms, self.const + other.const)
        return Vec(self.terms, self.const + np.asarray(other, dtype=float))

    @property
    def fixed(self):
        """Whether the vector is constant (a ground axis or point offset)."""
        return all(not np.any(T) for _, T in self.terms)

    @property
    def homogeneous(self):
        """Whether the vector is linear in ``q`` (no constant part)."""
        return not np.any(self.const)

    def matrix(self, n):
        """``L`` (3, n)."""
        L = np.zeros((3, n))
        for b, T in self.terms:
            L[:, 3 * b : 3 * b + 3] += T
        return L

    def value(self, q):
        """The vector (3,) at ``q`` (n,)."""
        return self.matrix(q.size) @ q + self.const


def coordinate(block):
    """The vector of coordinate block ``block`` (a point or a unit vector)."""
    return Vec(((block, np.eye(3)),), np.zeros(3))


def constant(value):
    """A constant vector (3,)."""
    return Vec((), np.asarray(value, dtype=float).copy())


def cross(axis, v):
    """``axis x v`` for a constant ``axis`` (3,): linear in q when ``v`` is."""
    S = skew(np.asarray(axis, dtype=float))
    return Vec(tuple((b, S @ T) for b, T in v.terms), S @ v.const)


def dot_constraint(n, a, b, value):
    """Quadratic data ``(A, b, c)`` of ``a . b - value = 0`` for vectors ``a``, ``b``."""
    La, Lb = a.matrix(n), b.matrix(n)
    return La.T @ Lb + Lb.T @ La, La.T @ b.const + Lb.T @ a.const, float(a.const @ b.const - value)


def second_moments(name, frame, mass, com, inertia):
    """Local first and second moments of a body from its mass, centre of mass and inertia tensor.

    Parameters
    ----------
    name : str
        The body, for the errors.
    frame : ndarray, shape (k, 3)
        Coordinates of the body's k basis vectors in a body-fixed orthonormal
        frame (m, or dimensionless for unit vectors); rank k.
    mass : float
        kg, positive.
    com : ndarray, shape (3,)
        Centre of mass relative to the body's origin point, body frame (m).
    inertia : ndarray, shape (3, 3)
        Inertia tensor about the centre of mass, body frame (kg m^2).

    Returns
    -------
    c_bar : ndarray, shape (k,)
        Local coordinates of the centre of mass, ``com = X c_bar``.
    J : ndarray, shape (k, k)
        ``int rho c c^T`` (kg), with ``J_com = tr(I)/2 * 1 - I`` moved to the
        origin, ``J_o = J_com + m com com^T``.

    Raises
    ------
    ParameterError
        For a non-physical inertia tensor, or mass off the span of the basis
        (naming the body and the inertia component).
    """
    X = np.asarray(frame, dtype=float).T
    com, inertia = np.asarray(com, dtype=float), np.asarray(inertia, dtype=float)
    if X.shape[0] != 3 or np.linalg.matrix_rank(X, tol=1e-12 * np.abs(X).max()) != X.shape[1]:
        raise ParameterError(f"{name}.frame", f"expected k <= 3 independent body vectors (k, 3), got {X.T.tolist()}")
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise ParameterError(f"{name}.com", f"expected 3 finite numbers (m), got {com.tolist()}")
    asymmetric = inertia.shape == (3, 3) and np.abs(inertia - inertia.T).max() > 1e-12 * np.abs(inertia).max()
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)) or asymmetric:
        raise ParameterError(f"{name}.inertia", "expected a finite symmetric inertia tensor (3, 3) (kg m^2)")
    inertia = 0.5 * (inertia + inertia.T)
    J_com = np.trace(inertia) / 2 * np.eye(3) - inertia
    scale = max(np.trace(inertia), mass * (com @ com), 1e-300)
    if np.linalg.eigvalsh(J_com).min() < -1e-12 * scale:
        raise ParameterError(
            f"{name}.inertia",
            f"not a physical inertia tensor: principal moments {np.linalg.eigvalsh(inertia).tolist()} kg m^2 "
            "must be non-negative and satisfy the triangle inequality",
        )
    N = np.linalg.svd(X.T)[2][X.shape[1] :].T  # (3, 3 - k): directions the basis does not span
    if N.size and np.abs(N.T @ com).max() > 1e-9 * max(np.sqrt(com @ com), np.abs(X).max()):
        raise ParameterError(f"{name}.com", f"centre of mass {com.tolist()} m off the span of the body's basis")
    if N.size:
        off = N.T @ J_com @ N
        worst = np.linalg.eigh(off)
        if worst[0][-1] > 1e-9 * scale:
            _refuse_off_span(name, worst[1][:, -1] @ N.T, inertia, worst[0][-1])
    X_pinv = np.linalg.pinv(X)
    return X_pinv @ com, X_pinv @ (J_com + mass * np.outer(com, com)) @ X_pinv.T


def _refuse_off_span(name, direction, inertia, moment):
    axis = int(np.argmax(np.abs(direction)))
    what = (
        f"inertia[{axis}][{axis}] = {inertia[axis, axis]:.4g} kg m^2 leaves tr(I)/2 - I[{axis}][{axis}] = {moment:.4g}"
        if abs(direction[axis]) > 1 - 1e-9
        else f"the second moment {moment:.4g} along {np.round(direction, 6).tolist()}"
    )
    raise ParameterError(
        f"{name}.inertia",
        f"{what} kg m^2 off the span of the body's basis vectors; a body given by fewer than 3 vectors has "
        "its mass in their span (a slender bar along x: inertia[0][0] = 0, inertia[1][1] = inertia[2][2])",
    )


def body_mass(n, origin, basis, mass, c_bar, J):
    """Mass matrix (n, n) of a body ``r = r_i + sum_k c_k X_k`` (see the module text)."""
    P0 = origin.matrix(n)
    L = [v.matrix(n) for v in basis]
    M = mass * P0.T @ P0
    for k, Lk in enumerate(L):
        M += mass * c_bar[k] * (P0.T @ Lk + Lk.T @ P0)
        for j, Lj in enumerate(L):
            M += J[k, j] * Lk.T @ Lj
    return M


def body_gravity(n, origin, basis, mass, c_bar, g):
    """Generalized gravity force (n,) (N) of a body: ``-m g (L_i + sum c_bar_k L_k)^T e_z``."""
    P = origin.matrix(n) + sum(c * v.matrix(n) for c, v in zip(c_bar, basis))
    return -mass * g * P[2]


def torque_tensors(n, axis, vector, length):
    """``(E, W)`` (n, n) and (n, n, n) of the generalized force ``(a x v) / L^2`` on ``v``'s coordinates.

    ``axis`` a constant unit vector (``W = 0``) or a coordinate one (``E = 0``);
    ``vector`` linear in q (``v . a = 0``, ``|v| = length`` by the constraints).
    ``H[i] = (E q)_i + q^T W[i] q``, ``W[i]`` symmetric.
    """
    Lv = vector.matrix(n) / length**2
    if axis.fixed:
        return Lv.T @ skew(axis.const) @ vector.matrix(n), np.zeros((n, n, n))
    La = axis.matrix(n)
    B = np.einsum("ki,kab,ap,bs->ips", Lv, EPS, La, vector.matrix(n))
    return np.zeros((n, n)), 0.5 * (B + B.swapaxes(1, 2))
