"""The plant's discrete map for the offline optimum: open-loop rollout and linearization.

:func:`plant_map` returns an object with

* ``rollout(q0, y0, U)`` -> ``(qs, ys)`` each (N+1, n): ``x_{k+1} = f(x_k, U_k)``,
  one :meth:`dynamics.Plant.step` per step, exactly as the closed loop applies
  it (NaN after a non-finite state);
* ``linearize(qs, ys, U, servo, t)`` -> ``(C, Az, Bz)``: in the tangent
  coordinates ``z_k`` of the state manifold at ``x_k`` (``dx_k = T_k z_k``,
  ``T_k`` orthonormal, (2n, r), r = 2n - 2m), ``Az_k = T_{k+1}^T A_k T_k``
  (N, r, r), ``Bz_k = T_{k+1}^T B_k`` (N, r, l) and ``C_k = d s / d z`` at
  ``t_k`` for k = 1..N (N, l_s, r).

Natural-coordinate models use the compiled forward-mode derivative of
:mod:`reduction._offline_kernels`; other models (or ``analytic=False``)
central finite differences of the plant step along the tangent basis.
"""

from __future__ import annotations

import numpy as np

from dynamics import Plant
from dynamics.plant import PROJECTION_ITER

from . import _offline_kernels as kernels

#: Relative step of the finite-difference linearization.
FD_STEP = 1e-6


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
        return kernels.rollout(q0, y0, np.ascontiguousarray(U), self.h, self.substeps, *self.data)

    def linearize(self, qs, ys, U, servo, t):
        T, Az, Bz, _ = kernels.linearize(qs, ys, np.ascontiguousarray(U), self.h, self.substeps, *self.data)
        return _servo_rows(servo, qs, t, T), Az, Bz

    def tangent_bases(self, qs, ys):
        _, A, b = self.data[:3]
        return np.stack([kernels.tangent_basis(q, y, A, b) for q, y in zip(qs, ys)])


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
        """Null space of ``[[Phi_q, 0], [d(Phi_q y)/dq, Phi_q]]`` (orthonormal, (2n, r))."""
        model = self.model
        m, n = model.m, model.n
        Phi = model.constraint_jacobian(q)
        Yq = np.stack([model.constraint_hessian_product(q, e) @ y for e in np.eye(m)])
        C = np.block([[Phi, np.zeros((m, n))], [Yq, Phi]])
        return np.linalg.svd(C)[2][2 * m :].T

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
