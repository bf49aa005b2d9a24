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
(forward mode, :func:`.derivative.step_jvp`: the operations of
:func:`dynamics.compiled.kernels.plant_step` differentiated by hand).  They lie in the tangent space at ``x_{k+1}``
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
from dynamics.compiled import phi_q_dense as _phi_q
from dynamics.compiled import plant_step_dense as plant_step
from dynamics.model import fused
from dynamics.tolerances import PROJECTION_ITER

from . import derivative, tangent
from .derivative import mm, mtm, step_jvp
from .derivative import rows as _rows
from .tangent import basis

#: Relative step of the finite-difference linearization.
FD_STEP = 1e-6


@njit(cache=True)
def rollout(q0, y0, U, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations):
    """States ``(q, y)`` each (N+1, n) of the plant driven by ``U`` (N, l) from ``(q0, y0)``.

    Stops at the first non-finite state (the rest stays NaN).
    """
    N, n = U.shape[0], q0.size
    qs = np.full((N + 1, n), np.nan)
    ys = np.full((N + 1, n), np.nan)
    qs[0], ys[0] = q0, y0
    for k in range(N):
        q, y = plant_step(qs[k], ys[k], U[k], dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations)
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
def linearize(qs, ys, U, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations):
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
        _, _, Dq, Dy = step_jvp(
            qs[k], ys[k], U[k], Dq, Dy, Du, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations
        )
        J = np.empty((2 * n, d))
        J[:n], J[n:] = Dq, Dy
        Z = mtm(T[k + 1], J)
        Az[k] = Z[:, :r]
        Bz[k] = Z[:, r:]
        out = J - mm(T[k + 1], Z)
        size = np.max(np.abs(J))
        if size > 0:
            leak = max(leak, np.max(np.abs(out)) / size)
    return T, Az, Bz, leak


# --- the map objects ---------------------------------------------------------


#: This module's kernels call :mod:`dynamics.compiled.kernels`'s: a cached one built against older sources
#: compiles anew (numba watches the defining file only).
forget_stale([sys.modules[__name__], derivative, tangent], sources=[kernels, tolerances])


def plant_map(plant_model, substeps, h, analytic=True):
    """The discrete map of ``plant_model`` with step ``h`` (s) and ``substeps`` RK4 substeps."""
    if analytic and fused(plant_model):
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
        _, A, b, c, E, Q, W_at, W_v = model.kernel_data()
        self.data = (model._mass_inverse(), A, b, c, E, Q, W_at, W_v, PROJECTION_ITER)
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
