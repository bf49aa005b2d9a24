"""Constrained multibody models in descriptor coordinates (seed eqs. 1-2).

The equations of motion are

    M qdd + C(q, qd) + Phi_q(q)^T lam = Q(q) + H(q) u,        phi(q) = 0,

with ``q`` (n) descriptor coordinates, ``phi`` (m) geometric constraints,
``u`` (l) inputs.  :class:`ConstrainedModel` is the interface the CTC step and
the plant use; :class:`NaturalCoordinateModel` implements it for planar
systems in natural coordinates, where every term has a closed form:

* ``M`` is constant;
* every constraint is a quadratic polynomial
  ``phi_k(q) = 1/2 q^T A_k q + b_k^T q + c_k``, so ``Phi_q = A q + b`` and the
  Hessians ``A_k`` are constant;
* every input column is linear in ``q``, ``H(q)[:, j] = E_j q``, or, for a
  spatial torque between two moving bodies about a joint axis, quadratic:
  ``H(q)[i, j] = (E_j q)_i + q^T W_ji q`` (:mod:`dynamics.spatial`), with a
  constant part ``e[j, i]`` where fixed points are not coordinates
  (:meth:`dynamics.spatial.SpatialSystem.build`);
* ``C = 0`` and ``Q`` is constant (gravity).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._linalg import solve
from .errors import ParameterError


class ConstrainedModel:
    """Interface of a constrained system for the CTC step and the plant.

    A subclass must provide, for ``q``, ``y`` of shape (n,) and ``u`` (l,):

    1. attributes ``n``, ``m``, ``l``, ``input_names`` (l,) and ``mass``
       (n, n), constant, kg or kg m^2;
    2. ``constraints(q)`` -> ``phi`` (m,);
    3. ``constraint_jacobian(q)`` -> ``Phi_q`` (m, n);
    4. ``constraint_hessian_product(q, lam)`` -> ``d(Phi_q^T lam)/dq`` (n, n);
    5. ``constraint_velocity_term(q, y)`` -> ``(d Phi_q/dt) y`` (m,);
    6. ``forces(q, y)`` -> ``Q - C`` (n,) and ``forces_jacobian(q, y)`` ->
       ``(dF/dq, dF/dy)`` each (n, n);
    7. ``input_matrix(q)`` -> ``H`` (n, l) and
       ``input_matrix_jacobian(q, u)`` -> ``d(H u)/dq`` (n, n);
    8. ``check_reachable(points, times)`` raising
       :class:`~dynamics.errors.WorkspaceError` for a path point the
       tracked point cannot reach.
    """

    n: int
    m: int
    l: int
    mass: np.ndarray
    input_names: tuple[str, ...]

    def accelerations(self, q, y, u):
        """Forward dynamics of the index-3 DAE at acceleration level.

        Solves ``M qdd + Phi_q^T lam = F + H u``, ``Phi_q qdd = -Phi_q' y``.

        Parameters
        ----------
        q, y : ndarray, shape (n,)
            Positions (m) and velocities (m/s), consistent with the
            constraints.
        u : ndarray, shape (l,)
            Inputs (N m).

        Returns
        -------
        qdd : ndarray, shape (n,)
            Accelerations (m/s^2).
        lam : ndarray, shape (m,)
            Lagrange multipliers.
        """
        M_inv = self._mass_inverse()
        Phi_q = self.constraint_jacobian(q)
        f = self.forces(q, y) + self.input_matrix(q) @ u
        M_inv_Phi_T = M_inv @ Phi_q.T
        lam = solve(
            Phi_q @ M_inv_Phi_T,
            Phi_q @ (M_inv @ f) + self.constraint_velocity_term(q, y),
        )
        return M_inv @ f - M_inv_Phi_T @ lam, lam

    def _mass_inverse(self):
        M_inv = getattr(self, "_M_inv", None)
        if M_inv is None:
            M_inv = np.linalg.inv(self.mass)
            object.__setattr__(self, "_M_inv", M_inv)
        return M_inv


@dataclass(frozen=True, eq=False)
class NaturalCoordinateModel(ConstrainedModel):
    """A planar system in natural coordinates with quadratic constraints.

    Parameters
    ----------
    mass : ndarray, shape (n, n)
        Constant mass matrix ``M``.
    A : ndarray, shape (m, n, n)
        Constraint Hessians; ``phi_k = 1/2 q^T A_k q + b_k^T q + c_k``.
    b : ndarray, shape (m, n)
    c : ndarray, shape (m,)
    E : ndarray, shape (l, n, n)
        Input tensors: column ``j`` of ``H(q)`` is ``E_j q``.
    gravity_force : ndarray, shape (n,)
        Constant generalized gravity force ``Q`` (N).
    input_names : tuple of str, length l
    point_names : tuple of str
        Names of the points whose coordinates are in ``q`` (planar: all of
        ``q``, (x, y) each; spatial: (x, y, z) each, beside unit vectors).
    joints : tuple of Joint
        The revolute joints an encoder reads (:mod:`dynamics.joints`):
        every actuated one, and the passive ones the system declares.
    reach : callable or None
        ``reach(points) -> (ok, reason)`` for an end-point path ``points``
        (T, 2): ``ok`` (T,) bool and ``reason(k)`` a text for point k; used
        by :meth:`check_reachable`.
    name : str
    W : ndarray, shape (l, n, n, n), or None
        Quadratic part of the input columns, symmetric in its last two
        axes: ``H(q)[i, j] = (E_j q)_i + q^T W[j, i] q``; None where every
        column is linear (the planar systems, torques about fixed axes).
    dim : int
        2 for a planar system, 3 for a spatial one.
    point_index : tuple of (int or None) or None
        Index in ``q`` of each named point's first coordinate (its ``dim``
        coordinates follow), None for a point in ``fixed_points``; None:
        ``dim * k`` for the k-th point.
    e : ndarray, shape (l, n), or None
        Constant part of the input columns:
        ``H(q)[i, j] = e[j, i] + (E_j q)_i + q^T W[j, i] q``; None: zero
        (every planar system).
    fixed_points : dict
        Name -> position (dim,) in m of each named point that is not in
        ``q`` (a spatial system's fixed points).
    """

    mass: np.ndarray
    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    E: np.ndarray
    gravity_force: np.ndarray
    input_names: tuple
    point_names: tuple
    joints: tuple = ()
    reach: object = None
    name: str = "natural"
    parameters: dict = field(default_factory=dict)
    W: np.ndarray | None = None
    dim: int = 2
    point_index: tuple | None = None
    e: np.ndarray | None = None
    fixed_points: dict = field(default_factory=dict)

    def __post_init__(self):
        n = self.mass.shape[0]
        if self.A.shape[1:] != (n, n) or self.E.shape[1:] != (n, n):
            raise ParameterError("tensors", f"{self.name}: tensor shapes disagree with n={n}")
        m, l = self.A.shape[0], self.E.shape[0]
        # flat views for cheap products: A q -> (m n, n) @ q ; lam . A -> lam @ (m, n n)
        object.__setattr__(self, "_A_rows", self.A.reshape(m * n, n))
        object.__setattr__(self, "_A_flat", self.A.reshape(m, n * n))
        object.__setattr__(self, "_E_rows", self.E.reshape(l * n, n))
        object.__setattr__(self, "_E_flat", self.E.reshape(l, n * n))
        if self.W is not None:
            if self.W.shape != (l, n, n, n):
                raise ParameterError("tensors", f"{self.name}: W has shape {self.W.shape}, expected {(l, n, n, n)}")
            if not np.allclose(self.W, self.W.swapaxes(2, 3), rtol=1e-12, atol=0.0):
                raise ParameterError("tensors", f"{self.name}: W must be symmetric in its last two axes")
            object.__setattr__(self, "_W_rows", self.W.reshape(l * n * n, n))
        if self.e is not None and self.e.shape != (l, n):
            raise ParameterError("tensors", f"{self.name}: e has shape {self.e.shape}, expected {(l, n)}")
        object.__setattr__(self, "_W_sparse", quadratic_entries(self.W, self.e))
        if self.point_index is None:
            object.__setattr__(self, "point_index", tuple(self.dim * k for k in range(len(self.point_names))))

    @property
    def n(self):
        return self.mass.shape[0]

    @property
    def m(self):
        return self.A.shape[0]

    @property
    def l(self):
        return self.E.shape[0]

    def kernel_data(self):
        """``(M, A, b, c, E, Q, W_at, W_v)``: the constant tensors of :mod:`dynamics.compiled.kernels`.

        ``W_at`` (k, 4) int64, ``W_v`` (k,): the nonzero entries of ``W``,
        ``W[j, i, a, b] = W_v[z]`` at ``W_at[z] = (j, i, a, b)`` (both of
        each symmetric pair), then those of ``e``, ``e[j, i] = W_v[z]`` at
        ``(j, i, -1, -1)``; k = 0 for a model with linear inputs
        (:func:`quadratic_entries`).
        """
        return (self.mass, self.A, self.b, self.c, self.E, self.gravity_force, *self._W_sparse)

    def accelerations(self, q, y, u):
        # the generic ConstrainedModel.accelerations, fused and compiled; numba loads at the first call,
        # not when the model is built (``servoreduce validate`` builds models and never steps them)
        from .compiled.kernels import accelerations

        return accelerations(q, y, u, self._mass_inverse(), self.A, self.b, self.E, self.gravity_force, *self._W_sparse)

    accelerations.__doc__ = ConstrainedModel.accelerations.__doc__

    def constraints(self, q):
        return 0.5 * (self.constraint_jacobian(q) + self.b) @ q + self.c

    def constraint_jacobian(self, q):
        return (self._A_rows @ q).reshape(self.b.shape) + self.b

    def constraint_hessian_product(self, q, lam):
        n = q.size
        return (lam @ self._A_flat).reshape(n, n)

    def constraint_velocity_term(self, q, y):
        return (self._A_rows @ y).reshape(self.b.shape) @ y

    def forces(self, q, y):
        return self.gravity_force

    def forces_jacobian(self, q, y):
        z = np.zeros((self.n, self.n))
        return z, z

    def input_matrix(self, q):
        H = (self._E_rows @ q).reshape(self.l, q.size)
        if self.W is not None:
            H = H + ((self._W_rows @ q).reshape(self.l * q.size, q.size) @ q).reshape(self.l, q.size)
        if self.e is not None:
            H = H + self.e
        return H.T

    def input_matrix_jacobian(self, q, u):
        n = q.size
        K = (u @ self._E_flat).reshape(n, n)
        if self.W is not None:  # d(q^T W_ji q)/dq = 2 W_ji q (W_ji symmetric)
            K = K + 2.0 * np.tensordot(u, self.W, axes=1) @ q
        return K

    def point(self, q, name):
        """Coordinates (x, y) or (x, y, z) in m of the point ``name``; ``q`` (..., n).

        A fixed point (``fixed_points``): its position, broadcast to (..., dim).
        """
        if name in self.fixed_points:
            return np.broadcast_to(self.fixed_points[name], q.shape[:-1] + (self.dim,))
        i = self.point_index[self.point_names.index(name)]
        return q[..., i : i + self.dim]

    def check_reachable(self, points, times):
        """Raise WorkspaceError at the first path point that is unreachable.

        Parameters
        ----------
        points : ndarray, shape (T, dim)
            Required positions (m) of the tracked point.
        times : ndarray, shape (T,)
            Times (s) of those positions.
        """
        from .errors import WorkspaceError

        if self.reach is None:
            return
        ok, reason = self.reach(points)
        if not np.all(ok):
            k = int(np.argmin(ok))
            where = ", ".join(f"{v:.4g}" for v in points[k])
            raise WorkspaceError(
                f"reference path leaves the workspace of {self.name} at t={times[k]:.4g} s: "
                f"point ({where}) m {reason(k)}"
            )


def fused(model):
    """Whether the compiled kernels of :mod:`dynamics.compiled` take ``model`` (its constant tensors)."""
    return hasattr(model, "kernel_data")


def quadratic_entries(W, e=None):
    """The nonzero entries of the quadratic input part ``W`` (l, n, n, n) and the constant ``e`` (l, n).

    Parameters
    ----------
    W : ndarray, shape (l, n, n, n), or None
    e : ndarray, shape (l, n), or None

    Returns
    -------
    at : ndarray of int64, shape (k, 4)
        ``(j, i, a, b)`` of each nonzero ``W[j, i, a, b]`` (both entries of
        a symmetric pair ``(a, b)``, ``(b, a)``), then ``(j, i, -1, -1)`` of
        each nonzero ``e[j, i]``; k = 0 when both are None.
    values : ndarray, shape (k,)
    """
    at, v = [np.empty((0, 4), dtype=np.int64)], [np.empty(0)]
    if W is not None:
        w = np.argwhere(W != 0).astype(np.int64).reshape(-1, 4)
        at.append(w)
        v.append(W[tuple(w.T)])
    if e is not None:
        c = np.argwhere(e != 0).astype(np.int64).reshape(-1, 2)
        at.append(np.column_stack([c, np.full((len(c), 2), -1, dtype=np.int64)]))
        v.append(e[tuple(c.T)])
    return np.ascontiguousarray(np.concatenate(at)), np.ascontiguousarray(np.concatenate(v), dtype=float)


# --- natural-coordinate primitives -----------------------------------------


def bar_mass(n, a, b, mass):
    """Mass matrix (n, n) of a homogeneous bar between points a and b.

    ``T = 1/2 int_0^1 mass |(1-s) r_a' + s r_b'|^2 ds`` gives
    ``mass * [[1/3, 1/6], [1/6, 1/3]]`` per coordinate direction.
    """
    M = np.zeros((n, n))
    for d in range(2):
        ia, ib = 2 * a + d, 2 * b + d
        M[ia, ia] += mass / 3
        M[ib, ib] += mass / 3
        M[ia, ib] += mass / 6
        M[ib, ia] += mass / 6
    return M


def length_constraint(n, a, b, length):
    """Quadratic data ``(A, b, c)`` of ``|r_b - r_a|^2 - length^2 = 0``."""
    A = np.zeros((n, n))
    for d in range(2):
        ia, ib = 2 * a + d, 2 * b + d
        A[ia, ia] += 2
        A[ib, ib] += 2
        A[ia, ib] -= 2
        A[ib, ia] -= 2
    return A, np.zeros(n), -(length**2)


def fixed_coordinate_constraint(n, index, value):
    """Quadratic data ``(A, b, c)`` of ``q[index] - value = 0``."""
    b = np.zeros(n)
    b[index] = 1.0
    return np.zeros((n, n)), b, -value


def bar_torque_tensor(n, a, b, length):
    """Tensor ``E`` (n, n) with ``E q = d(omega)/d(qd)`` for the bar a -> b.

    ``omega = ((xb-xa)(yb'-ya') - (yb-ya)(xb'-xa')) / L^2`` is the bar's
    angular velocity (rad/s); a torque T on the bar does the generalized
    force ``T d(omega)/d(qd)`` (DESIGN.md).
    """
    E = np.zeros((n, n))
    xa, ya, xb, yb = 2 * a, 2 * a + 1, 2 * b, 2 * b + 1
    inv = 1.0 / length**2
    # d omega / d xa' = (yb - ya)/L^2 ;  d omega / d ya' = -(xb - xa)/L^2
    # d omega / d xb' = -(yb - ya)/L^2 ; d omega / d yb' = (xb - xa)/L^2
    for row, sign in ((xa, 1.0), (xb, -1.0)):
        E[row, yb] += sign * inv
        E[row, ya] -= sign * inv
    for row, sign in ((ya, -1.0), (yb, 1.0)):
        E[row, xb] += sign * inv
        E[row, xa] -= sign * inv
    return E
