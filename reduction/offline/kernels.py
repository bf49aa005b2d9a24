"""The plant's discrete map for the offline optimum: open-loop rollout and linearization.

:func:`plant_map` returns an object with

* ``rollout(q0, y0, U)`` -> ``(qs, ys)`` each (N+1, n): ``x_{k+1} = f(x_k, U_k)``,
  one :meth:`dynamics.Plant.step` per step, exactly as the closed loop applies
  it (NaN after a non-finite state);
* ``linearize(qs, ys, U, servo, t)`` -> ``(C, Az, Bz)`` in the minimal tangent
  coordinates of the state manifold ``{phi(q) = 0, Phi_q(q) y = 0}``:
  ``dx_k = T_k z_k`` with ``T_k`` (2n, r), r = 2n - 2m, an orthonormal basis
  of the tangent space at ``x_k``; ``Az_k = T_{k+1}^T A_k T_k`` (N, r, r),
  ``Bz_k = T_{k+1}^T B_k`` (N, r, l) and ``C_k = d s / d z`` at ``t_k`` for
  k = 1..N (N, l_s, r).

Natural-coordinate models use the compiled kernels below: ``A_k T_k`` and
``B_k`` are the directional derivatives of one RK4 step with projection
(forward mode, the operations of :func:`dynamics.compiled.kernels.plant_step`
differentiated by hand).  They lie in the tangent space at ``x_{k+1}``
because the step ends with the projection onto the manifold, so
``T_{k+1}^T`` loses nothing.  Other models (or ``analytic=False``) use
central finite differences of :meth:`dynamics.Plant.step` along the tangent
basis; ``tests/reduction/test_offline.py`` checks one against the other.
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit

from dynamics import Plant, tolerances
from dynamics.compiled import forget_stale, kernels
from dynamics.compiled import input_matrix_dense as _input_matrix
from dynamics.compiled import phi_q_dense as _phi_q
from dynamics.compiled import plant_step_dense as plant_step
from dynamics.tolerances import PROJECTION_ITER

from . import tangent
from .tangent import basis

#: Relative step of the finite-difference linearization.
FD_STEP = 1e-6


@njit(cache=True)
def _rows(A, v):
    """``R`` (m, n) with ``R[k] = A_k v``."""
    m, n = A.shape[0], A.shape[1]
    R = np.empty((m, n))
    for k in range(m):
        R[k] = A[k] @ v
    return R


@njit(cache=True)
def _combine(A, w):
    """``sum_k w_k A_k`` (n, n)."""
    K = np.zeros((A.shape[1], A.shape[2]))
    for k in range(A.shape[0]):
        K += w[k] * A[k]
    return K


@njit(cache=True)
def _acc_jvp(q, y, u, Dq, Dy, Du, M_inv, A, b, E, Q):
    """Accelerations ``a`` of the plant and their derivatives ``Da`` along directions (n, d).

    ``M a + Phi^T lam = Q + H(q) u``, ``Phi a = -gamma``, ``gamma_k = y^T A_k y``.
    With ``g = H Du + (sum_j u_j E_j - sum_k lam_k A_k) Dq``:
    ``Dlam = S^{-1} (R_a Dq + 2 R_y Dy + W^T g)``, ``Da = M^{-1} g - W Dlam``,
    ``W = M^{-1} Phi^T``, ``S = Phi W``, ``R_v[k] = (A_k v)^T``.
    """
    Phi = _phi_q(A, b, q)
    H = _input_matrix(E, q)
    W = M_inv @ Phi.T
    S = Phi @ W
    a0 = M_inv @ (Q + H @ u)
    m = b.shape[0]
    gamma = np.empty(m)
    for k in range(m):
        gamma[k] = y @ (A[k] @ y)
    lam = np.linalg.solve(S, Phi @ a0 + gamma)
    a = a0 - W @ lam
    g = H @ Du + (_combine(E, u) - _combine(A, lam)) @ Dq
    Dlam = np.linalg.solve(S, _rows(A, a) @ Dq + 2.0 * (_rows(A, y) @ Dy) + W.T @ g)
    return a, M_inv @ g - W @ Dlam


@njit(cache=True)
def _project_jvp(q, y, Dq, Dy, M_inv, A, b, c, iterations):
    """The plant's projection and its derivative.

    Each position iteration ``q <- q - W mu``, ``mu = S^{-1} phi``, and the
    velocity projection ``y <- y - W nu``, ``nu = S^{-1} Phi y``, differentiated.
    The first position iteration is always differentiated: a perturbed state
    leaves ``phi = 0`` at first order even where the unperturbed one is within
    round-off (the kernel's early exit).
    """
    m = b.shape[0]
    for it in range(iterations):
        Phi = _phi_q(A, b, q)
        phi = np.empty(m)
        for k in range(m):
            phi[k] = 0.5 * np.dot(Phi[k] + b[k], q) + c[k]
        if it > 0 and np.max(np.abs(phi)) < 1e-15:
            break
        W = M_inv @ Phi.T
        S = Phi @ W
        mu = np.linalg.solve(S, phi)
        Lmu = _combine(A, mu)
        dmu = np.linalg.solve(S, Phi @ Dq - _rows(A, W @ mu) @ Dq - W.T @ (Lmu @ Dq))
        Dq = Dq - M_inv @ (Lmu @ Dq) - W @ dmu
        q = q - W @ mu
    Phi = _phi_q(A, b, q)
    W = M_inv @ Phi.T
    S = Phi @ W
    nu = np.linalg.solve(S, Phi @ y)
    Lnu = _combine(A, nu)
    dnu = np.linalg.solve(S, _rows(A, y) @ Dq + Phi @ Dy - _rows(A, W @ nu) @ Dq - W.T @ (Lnu @ Dq))
    Dy = Dy - M_inv @ (Lnu @ Dq) - W @ dnu
    return q, y - W @ nu, Dq, Dy


@njit(cache=True)
def step_jvp(q, y, u, Dq, Dy, Du, dt, substeps, M_inv, A, b, c, E, Q, iterations):
    """One plant step (RK4 substeps with projection) and its derivative along (Dq, Dy, Du)."""
    dt = dt / substeps
    for _ in range(substeps):
        a1, D1 = _acc_jvp(q, y, u, Dq, Dy, Du, M_inv, A, b, E, Q)
        q2, y2 = q + 0.5 * dt * y, y + 0.5 * dt * a1
        Dq2, Dy2 = Dq + 0.5 * dt * Dy, Dy + 0.5 * dt * D1
        a2, D2 = _acc_jvp(q2, y2, u, Dq2, Dy2, Du, M_inv, A, b, E, Q)
        q3, y3 = q + 0.5 * dt * y2, y + 0.5 * dt * a2
        Dq3, Dy3 = Dq + 0.5 * dt * Dy2, Dy + 0.5 * dt * D2
        a3, D3 = _acc_jvp(q3, y3, u, Dq3, Dy3, Du, M_inv, A, b, E, Q)
        q4, y4 = q + dt * y3, y + dt * a3
        Dq4, Dy4 = Dq + dt * Dy3, Dy + dt * D3
        a4, D4 = _acc_jvp(q4, y4, u, Dq4, Dy4, Du, M_inv, A, b, E, Q)
        q = q + dt / 6 * (y + 2 * y2 + 2 * y3 + y4)
        y = y + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        Dq = Dq + dt / 6 * (Dy + 2 * Dy2 + 2 * Dy3 + Dy4)
        Dy = Dy + dt / 6 * (D1 + 2 * D2 + 2 * D3 + D4)
        q, y, Dq, Dy = _project_jvp(q, y, Dq, Dy, M_inv, A, b, c, iterations)
    return q, y, Dq, Dy


@njit(cache=True)
def rollout(q0, y0, U, dt, substeps, M_inv, A, b, c, E, Q, iterations):
    """States ``(q, y)`` each (N+1, n) of the plant driven by ``U`` (N, l) from ``(q0, y0)``.

    Stops at the first non-finite state (the rest stays NaN).
    """
    N, n = U.shape[0], q0.size
    qs = np.full((N + 1, n), np.nan)
    ys = np.full((N + 1, n), np.nan)
    qs[0], ys[0] = q0, y0
    for k in range(N):
        q, y = plant_step(qs[k], ys[k], U[k], dt, substeps, M_inv, A, b, c, E, Q, iterations)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(y))):
            break
        qs[k + 1], ys[k + 1] = q, y
    return qs, ys


@njit(cache=True)
def tangent_basis(q, y, A, b):
    """Orthonormal basis (2n, 2n-2m) of the tangent space of ``{phi = 0, Phi_q y = 0}`` at ``(q, y)``.

    The null space of ``[[Phi_q, 0], [R_y, Phi_q]]``, ``R_y[k] = (A_k y)^T``
    the derivative of ``Phi_q y`` with respect to ``q`` (:func:`.tangent.basis`).
    """
    return basis(_phi_q(A, b, q), _rows(A, y))


@njit(cache=True)
def linearize(qs, ys, U, dt, substeps, M_inv, A, b, c, E, Q, iterations):
    """Tangent-linear plant map along a trajectory.

    Parameters
    ----------
    qs, ys : ndarray, shape (N+1, n)
        States of the trajectory driven by ``U`` (N, l).

    Returns
    -------
    T : ndarray, shape (N+1, 2n, r)
        Tangent bases, ``r = 2n - 2m``.
    Az : ndarray, shape (N, r, r)
        ``T_{k+1}^T A_k T_k``.
    Bz : ndarray, shape (N, r, l)
        ``T_{k+1}^T B_k``.
    leak : float
        Largest part of ``[A_k T_k, B_k]`` outside the tangent space at
        ``x_{k+1}`` relative to its size (round-off when all is well).
    """
    N, l = U.shape
    n, m = qs.shape[1], b.shape[0]
    r = 2 * n - 2 * m
    T = np.empty((N + 1, 2 * n, r))
    for k in range(N + 1):
        T[k] = tangent_basis(qs[k], ys[k], A, b)
    Az = np.empty((N, r, r))
    Bz = np.empty((N, r, l))
    leak = 0.0
    d = r + l
    for k in range(N):
        Dq = np.zeros((n, d))
        Dy = np.zeros((n, d))
        Du = np.zeros((l, d))
        Dq[:, :r] = T[k, :n]
        Dy[:, :r] = T[k, n:]
        for j in range(l):
            Du[j, r + j] = 1.0
        _, _, Dq, Dy = step_jvp(qs[k], ys[k], U[k], Dq, Dy, Du, dt, substeps, M_inv, A, b, c, E, Q, iterations)
        J = np.empty((2 * n, d))
        J[:n], J[n:] = Dq, Dy
        Z = T[k + 1].T @ J
        Az[k] = Z[:, :r]
        Bz[k] = Z[:, r:]
        out = J - T[k + 1] @ Z
        size = np.max(np.abs(J))
        if size > 0:
            leak = max(leak, np.max(np.abs(out)) / size)
    return T, Az, Bz, leak


# --- the map objects ---------------------------------------------------------


#: This module's kernels call :mod:`dynamics.compiled.kernels`'s: a cached one built against older sources
#: compiles anew (numba watches the defining file only).
forget_stale([sys.modules[__name__]], sources=[kernels, tolerances, tangent])


def plant_map(plant_model, substeps, h, analytic=True):
    """The discrete map of ``plant_model`` with step ``h`` (s) and ``substeps`` RK4 substeps."""
    if analytic and hasattr(plant_model, "kernel_data"):
        return CompiledMap(plant_model, substeps, h)
    return FiniteDifferenceMap(plant_model, substeps, h)


def _servo_rows(servo, qs, t, T):
    """``C_k = G_q(q_k, t_k) T_k[:n]`` for k = 1..N."""
    n = qs.shape[1]
    if hasattr(servo, "G"):  # linear servo constraints: G_q constant
        return np.einsum("in,knr->kir", servo.G, T[1:, :n])
    return np.stack([servo.jacobian(qs[k], t[k]) @ T[k, :n] for k in range(1, qs.shape[0])])


class CompiledMap:
    def __init__(self, model, substeps, h):
        _, A, b, c, E, Q = model.kernel_data()
        self.data = (model._mass_inverse(), A, b, c, E, Q, PROJECTION_ITER)
        self.h, self.substeps = float(h), int(substeps)

    def rollout(self, q0, y0, U):
        return rollout(q0, y0, np.ascontiguousarray(U), self.h, self.substeps, *self.data)

    def linearize(self, qs, ys, U, servo, t):
        T, Az, Bz, _ = linearize(qs, ys, np.ascontiguousarray(U), self.h, self.substeps, *self.data)
        return _servo_rows(servo, qs, t, T), Az, Bz

    def tangent_bases(self, qs, ys):
        _, A, b = self.data[:3]
        return np.stack([tangent_basis(q, y, A, b) for q, y in zip(qs, ys)])


class FiniteDifferenceMap:
    """Any :class:`~dynamics.model.ConstrainedModel`: central differences of :meth:`Plant.step`."""

    def __init__(self, model, substeps, h):
        self.model = model
        self.plant = Plant(model, substeps)
        self.h = float(h)

    def step(self, q, y, u):
        return self.plant.step(q, y, u, self.h)

    def rollout(self, q0, y0, U):
        N, n = U.shape[0], q0.size
        qs, ys = np.full((N + 1, n), np.nan), np.full((N + 1, n), np.nan)
        qs[0], ys[0] = q0, y0
        for k in range(N):
            q, y = self.step(qs[k], ys[k], U[k])
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(y))):
                break
            qs[k + 1], ys[k + 1] = q, y
        return qs, ys

    def tangent_basis(self, q, y):
        """Null space of ``[[Phi_q, 0], [d(Phi_q y)/dq, Phi_q]]`` (orthonormal, (2n, r); :func:`.tangent.basis`)."""
        model = self.model
        m = model.m
        Phi = model.constraint_jacobian(q)
        Yq = np.stack([model.constraint_hessian_product(q, e) @ y for e in np.eye(m)])
        return basis(np.ascontiguousarray(Phi, dtype=float), np.ascontiguousarray(Yq, dtype=float))

    def tangent_bases(self, qs, ys):
        return np.stack([self.tangent_basis(q, y) for q, y in zip(qs, ys)])

    def linearize(self, qs, ys, U, servo, t):
        N, l = U.shape
        n = qs.shape[1]
        T = self.tangent_bases(qs, ys)
        r = T.shape[2]
        Az, Bz = np.empty((N, r, r)), np.empty((N, r, l))
        for k in range(N):
            x = np.concatenate([qs[k], ys[k]])
            J = np.empty((2 * n, r + l))
            for i in range(r + l):
                dx, du = (T[k][:, i], np.zeros(l)) if i < r else (np.zeros(2 * n), np.eye(l)[i - r])
                eps = FD_STEP * (1.0 + (np.abs(x).max() if i < r else np.abs(U[k]).max()))
                plus = self.step(x[:n] + eps * dx[:n], x[n:] + eps * dx[n:], U[k] + eps * du)
                minus = self.step(x[:n] - eps * dx[:n], x[n:] - eps * dx[n:], U[k] - eps * du)
                J[:, i] = (np.concatenate(plus) - np.concatenate(minus)) / (2 * eps)
            Z = T[k + 1].T @ J
            Az[k], Bz[k] = Z[:, :r], Z[:, r:]
        return _servo_rows(servo, qs, t, T), Az, Bz
