"""Compiled kernels for natural-coordinate models (numba).

The same mathematics as the generic, model-interface code in
:mod:`dynamics.ctc` and :meth:`dynamics.model.ConstrainedModel.accelerations`,
fused into one call for models whose data are constant tensors:

* ``Phi_q = A q + b`` with ``A`` (m, n, n), ``b`` (m, n);
  ``phi_k = 1/2 q^T A_k q + b_k^T q + c_k``;
* ``H[i, j] = e[j, i] + (E_j q)_i + q^T W_ji q`` with ``E`` (l, n, n), and
  ``W`` (l, n, n, n) and ``e`` (l, n) as their nonzero entries,
  ``W[j, i, a, b] = W_v[z]`` at ``W_at[z] = (j, i, a, b)`` and
  ``e[j, i] = W_v[z]`` at ``W_at[z] = (j, i, -1, -1)``
  (:func:`dynamics.model.quadratic_entries`; none for a model with linear
  inputs);
* ``M`` constant, ``F = Q`` constant;
* linear servo constraints ``phi_s = G q - r(t)``, ``G`` (l, n) constant.

``tests/dynamics/test_kernels.py`` checks them against the generic code.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _phi_q(A, b, q):
    m, n = b.shape
    Phi = b.copy()
    for k in range(m):
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += A[k, i, j] * q[j]
            Phi[k, i] += s
    return Phi


@njit(cache=True)
def _input_matrix(E, W_at, W_v, q):
    """``H`` (n, l): ``H[i, j] = e[j, i] + (E_j q)_i + q^T W_ji q``."""
    l, n = E.shape[0], E.shape[1]
    H = np.empty((n, l))
    for j in range(l):
        for i in range(n):
            s = 0.0
            for k in range(n):
                s += E[j, i, k] * q[k]
            H[i, j] = s
    for z in range(W_v.size):
        a = W_at[z, 2]
        H[W_at[z, 1], W_at[z, 0]] += W_v[z] if a < 0 else W_v[z] * q[a] * q[W_at[z, 3]]
    return H


@njit(cache=True)
def _add_quadratic_jacobian(W_at, W_v, w, q, scale, K):
    """``K += scale sum_j w_j 2 W_j q``: the quadratic part of ``d(H w)/dq`` (n, n), scaled (``e``: none)."""
    for z in range(W_v.size):
        if W_at[z, 2] >= 0:
            K[W_at[z, 1], W_at[z, 2]] += scale * 2.0 * w[W_at[z, 0]] * W_v[z] * q[W_at[z, 3]]


@njit(cache=True)
def ctc_residual(q0, y0, y, lam, u, h, P, D, M, A, b, c, E, Q, W_at, W_v, G, r, c_s, bias, jacobian, fb, fc, ws):
    """Residual ``[R5, R6, R7]`` and Jacobian of the CTC step (see :mod:`dynamics.ctc`).

    ``fb``, ``fc`` (l,) and ``ws``: the joint friction the step models
    (:mod:`dynamics.friction`), at ``y``; empty ``fb``, ``fc``: none.
    Returns ``(R, J)`` with ``J`` of shape (0, 0) when ``jacobian`` is False.
    """
    n, m, l = q0.size, b.shape[0], u.size
    q = q0 + h * y
    dy = y - y0
    Phi = _phi_q(A, b, q)
    H = _input_matrix(E, W_at, W_v, q)
    u_f = u  # the inputs less the friction torques
    slope = np.zeros(l)
    if fb.size:
        w = H.T @ y
        th = np.tanh(w / ws)
        u_f = u - (fb * w + fc * th)
        slope = fb + fc / ws * (1.0 - th * th)
    N = n + m + l
    R = np.empty(N)
    R[:n] = M @ dy / h - Q + Phi.T @ lam - H @ u_f
    for k in range(m):
        R[n + k] = (0.5 * np.dot(Phi[k] + b[k], q) + c[k]) / (h * h)
    R[n + m :] = G @ dy / h + bias + D * (G @ y + c_s) + P * (G @ q - r)
    if not jacobian:
        return R, np.empty((0, 0))
    J = np.zeros((N, N))
    K = np.zeros((n, n))  # sum_k lam_k A_k - sum_j u_f,j (E_j + 2 W_j q)
    for k in range(m):
        K += lam[k] * A[k]
    for j in range(l):
        K -= u_f[j] * E[j]
    _add_quadratic_jacobian(W_at, W_v, u_f, q, -1.0, K)
    J[:n, :n] = M / h + h * K
    if fb.size:  # + H diag(tau') dw/dy, dw_j/dy = H[:, j] + h (E_j + 2 W_j q)^T y
        dw = np.empty((l, n))
        for j in range(l):
            dw[j] = H[:, j] + h * (E[j].T @ y)
        for z in range(W_v.size):  # (2 W_j q)^T y: d/dq_a of sum_i y_i q^T W_ji q
            if W_at[z, 2] >= 0:
                dw[W_at[z, 0], W_at[z, 2]] += 2.0 * h * W_v[z] * y[W_at[z, 1]] * q[W_at[z, 3]]
        for j in range(l):
            J[:n, :n] += slope[j] * np.outer(H[:, j], dw[j])
    J[:n, n : n + m] = Phi.T
    J[:n, n + m :] = -H
    J[n : n + m, :n] = Phi / h
    J[n + m :, :n] = G * (1.0 / h + D + P * h)
    return R, J


@njit(cache=True)
def accelerations(q, y, u, M_inv, A, b, E, Q, W_at, W_v):
    """``(qdd, lam)`` of ``M qdd + Phi_q^T lam = Q + H u``, ``Phi_q qdd = -Phi_q' y``."""
    Phi = _phi_q(A, b, q)
    f = Q + _input_matrix(E, W_at, W_v, q) @ u
    W = M_inv @ Phi.T
    a0 = M_inv @ f
    m = b.shape[0]
    gamma = np.empty(m)
    for k in range(m):
        gamma[k] = y @ (A[k] @ y)
    lam = np.linalg.solve(Phi @ W, Phi @ a0 + gamma)
    return a0 - W @ lam, lam


@njit(cache=True)
def _project(q, y, M_inv, A, b, c, iterations):
    """Mass-weighted projection onto ``phi = 0`` and ``Phi_q y = 0`` (see :func:`dynamics.plant.project`)."""
    m = b.shape[0]
    for _ in range(iterations):
        Phi = _phi_q(A, b, q)
        phi = np.empty(m)
        for k in range(m):
            phi[k] = 0.5 * np.dot(Phi[k] + b[k], q) + c[k]
        if np.max(np.abs(phi)) < 1e-15:
            break
        W = M_inv @ Phi.T
        q = q - W @ np.linalg.solve(Phi @ W, phi)
    Phi = _phi_q(A, b, q)
    W = M_inv @ Phi.T
    return q, y - W @ np.linalg.solve(Phi @ W, Phi @ y)


@njit(cache=True)
def friction_inputs(q, y, u, E, W_at, W_v, fb, fc, ws):
    """``u - tau(H(q)^T y)``: the inputs with the joints' friction torques (:mod:`dynamics.friction`)."""
    H = _input_matrix(E, W_at, W_v, q)
    out = u.copy()
    for j in range(u.size):
        w = 0.0
        for i in range(q.size):
            w += H[i, j] * y[i]
        out[j] -= fb[j] * w + fc[j] * np.tanh(w / ws)
    return out


@njit(cache=True)
def _stage(q, y, u, M_inv, A, b, E, Q, W_at, W_v, fb, fc, ws):
    """One RK4 stage's accelerations with the joints' friction."""
    return accelerations(q, y, friction_inputs(q, y, u, E, W_at, W_v, fb, fc, ws), M_inv, A, b, E, Q, W_at, W_v)[0]


@njit(cache=True)
def plant_step_friction(q, y, u, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations, fb, fc, ws):
    """RK4 substeps with projection and joint friction ``b`` = ``fb``, ``F_c`` = ``fc`` (l,), ``w_s`` = ``ws``."""
    dt = dt / substeps
    for _ in range(substeps):
        a1 = _stage(q, y, u, M_inv, A, b, E, Q, W_at, W_v, fb, fc, ws)
        q2, y2 = q + 0.5 * dt * y, y + 0.5 * dt * a1
        a2 = _stage(q2, y2, u, M_inv, A, b, E, Q, W_at, W_v, fb, fc, ws)
        q3, y3 = q + 0.5 * dt * y2, y + 0.5 * dt * a2
        a3 = _stage(q3, y3, u, M_inv, A, b, E, Q, W_at, W_v, fb, fc, ws)
        q4, y4 = q + dt * y3, y + dt * a3
        a4 = _stage(q4, y4, u, M_inv, A, b, E, Q, W_at, W_v, fb, fc, ws)
        q = q + dt / 6 * (y + 2 * y2 + 2 * y3 + y4)
        y = y + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        q, y = _project(q, y, M_inv, A, b, c, iterations)
    return q, y


@njit(cache=True)
def plant_step(q, y, u, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations):
    """RK4 substeps with projection (see :class:`dynamics.plant.Plant`), without friction.

    :func:`plant_step_friction` is the same with joint friction; this one is kept apart so the
    friction-free step stays what it was, operation for operation.
    """
    dt = dt / substeps
    for _ in range(substeps):
        a1 = accelerations(q, y, u, M_inv, A, b, E, Q, W_at, W_v)[0]
        q2, y2 = q + 0.5 * dt * y, y + 0.5 * dt * a1
        a2 = accelerations(q2, y2, u, M_inv, A, b, E, Q, W_at, W_v)[0]
        q3, y3 = q + 0.5 * dt * y2, y + 0.5 * dt * a2
        a3 = accelerations(q3, y3, u, M_inv, A, b, E, Q, W_at, W_v)[0]
        q4, y4 = q + dt * y3, y + dt * a3
        a4 = accelerations(q4, y4, u, M_inv, A, b, E, Q, W_at, W_v)[0]
        q = q + dt / 6 * (y + 2 * y2 + 2 * y3 + y4)
        y = y + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        q, y = _project(q, y, M_inv, A, b, c, iterations)
    return q, y
