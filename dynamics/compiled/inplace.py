"""Allocation-free compiled kernels of the closed loop (numba).

The mathematics of :mod:`dynamics.compiled.kernels` (the CTC residual and Jacobian,
forward dynamics, RK4 with projection) written into work arrays the caller
allocates once per run, with the small LU of :mod:`dynamics.compiled.lu`.  Used by the compiled closed loop
(:mod:`reduction.loop.compiled.loop`); ``tests/reduction/test_engines.py`` compares that
loop with the Python one, and ``tests/dynamics/test_inplace.py`` each kernel
with :mod:`dynamics.compiled.kernels`.

Model data, as one tuple ``model = (M, M_inv, A_at, A_v, b, c, E_at, E_v, Q, fb, fc, ws)``
(:func:`model_data`): ``M``, ``M_inv`` (n, n); the constraint Hessians
``A`` (m, n, n) of ``phi_k = 1/2 q^T A_k q + b_k^T q + c_k`` as their
nonzero entries, ``A[k, i, j] = A_v[z]`` at ``A_at[z] = (k, i, j)``;
``b`` (m, n), ``c`` (m,); the input columns ``H[i, j] = e[j, i] + (E_j q)_i + q^T W_ji q``
as the entries of ``E`` (l, n, n), of ``W`` (l, n, n, n) and of ``e`` (l, n) in one list
(:func:`input_entries`): ``E_at[z] = (j, i, a, -1)`` for ``E[j, i, a] = E_v[z]``,
``E_at[z] = (j, i, a, b)`` for ``W[j, i, a, b] = E_v[z]``, ``E_at[z] = (j, i, -1, -1)``
for ``e[j, i] = E_v[z]`` (none of the last two for a planar model: one list keeps
the tuple, its numba type and the planar step's cost as they were); ``Q`` (n,) the constant generalized force (N);
``fb``, ``fc`` (l,) and ``ws`` the joint friction ``tau_j = fb_j w_j + fc_j
tanh(w_j / ws)``, ``w = H^T y`` (:mod:`dynamics.friction`), with ``fb``, ``fc``
empty for none (that path is the friction-free one, unchanged).
A bar's constraint or torque touches four coordinates, so the sparse form
costs a few dozen products where the dense one costs m n^2.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lu import lu_apply, lu_factor


def sparse(T):
    """Nonzero entries of a tensor (r, n, n): indices (nnz, 3) and values (nnz,)."""
    at = np.argwhere(T != 0).astype(np.int64).reshape(-1, 3)
    return at, np.ascontiguousarray(T[tuple(at.T)], dtype=float)


def model_data(model, friction=None):
    """The tuple ``(M, M_inv, A_at, A_v, b, c, E_at, E_v, Q, fb, fc, ws)`` of a natural-coordinate model.

    ``friction`` (:class:`dynamics.friction.Friction` or None): the joint
    friction the kernels apply to this model.
    """
    M, A, b, c, E, Q, W_at, W_v = model.kernel_data()
    f = np.ascontiguousarray
    dense = [f(a, dtype=float) for a in (M, model._mass_inverse(), b, c, Q)]
    none = np.empty(0)
    fr = (none, none, 1.0) if friction is None else friction.coefficients(model.l)
    return (*dense[:2], *sparse(A), *dense[2:4], *input_entries(E, W_at, W_v), dense[4], *fr)


def input_entries(E, W_at, W_v):
    """The entries (k, 4) int64 and (k,) of ``E`` (l, n, n), ``(j, i, a, -1)``, then of ``W``, ``(j, i, a, b)``,
    and of ``e``, ``(j, i, -1, -1)``.

    ``W_at``, ``W_v``: ``W``'s and ``e``'s entries (:func:`dynamics.model.quadratic_entries`).
    """
    at, v = sparse(E)
    at = np.concatenate([np.column_stack([at, np.full(len(at), -1, dtype=np.int64)]), W_at]).astype(np.int64)
    return np.ascontiguousarray(at), np.ascontiguousarray(np.concatenate([v, W_v]), dtype=float)


@njit(cache=True)
def phi_q(A_at, A_v, b, q, Phi):
    """``Phi = A q + b`` (m, n) into ``Phi``."""
    m, n = b.shape
    for k in range(m):
        for i in range(n):
            Phi[k, i] = b[k, i]
    for z in range(A_v.size):
        Phi[A_at[z, 0], A_at[z, 1]] += A_v[z] * q[A_at[z, 2]]


@njit(cache=True)
def input_matrix(E_at, E_v, q, H):
    """``H[i, j] = (E_j q)_i + q^T W_ji q`` (n, l) into ``H`` (the entries of :func:`input_entries`)."""
    n, l = H.shape
    for i in range(n):
        for j in range(l):
            H[i, j] = 0.0
    for z in range(E_v.size):
        a, b = E_at[z, 2], E_at[z, 3]
        if a < 0:  # e[j, i]
            H[E_at[z, 1], E_at[z, 0]] += E_v[z]
        else:
            s = E_v[z] * q[a]
            H[E_at[z, 1], E_at[z, 0]] += s if b < 0 else s * q[b]


@njit(cache=True)
def _input_slope(E_at, E_v, q, z):
    """Entry ``z``'s part of ``dH[i, j]/dq_a``: ``E_v[z]``, or ``2 E_v[z] q_b`` for one of ``W`` (symmetric)."""
    b = E_at[z, 3]
    return E_v[z] if b < 0 else 2.0 * E_v[z] * q[b]


@njit(cache=True)
def ctc_residual(q0, y0, y, lam, u, h, P, D, model, G, r, c_s, bias, R, q, dy, Phi, H, tf):
    """The residual ``[R5, R6, R7]`` (n + m + l,) of the CTC step into ``R`` (see :mod:`dynamics.ctc`).

    Leaves ``q = q0 + h y``, ``dy = y - y0``, ``Phi_q(q)``, ``H(q)`` and,
    with friction, its torques ``tf[0]`` and slopes ``tf[1]`` (2, l) at ``y``
    in the work arrays for :func:`ctc_jacobian`.
    """
    M, _, A_at, A_v, b, c, E_at, E_v, Q, fb, fc, ws = model
    n, m, l = q0.size, b.shape[0], u.size
    for i in range(n):
        q[i] = q0[i] + h * y[i]
        dy[i] = y[i] - y0[i]
    phi_q(A_at, A_v, b, q, Phi)
    input_matrix(E_at, E_v, q, H)
    if fb.size:
        _friction(H, y, fb, fc, ws, tf)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += M[i, j] * dy[j]
        s = s / h - Q[i]
        for k in range(m):
            s += Phi[k, i] * lam[k]
        for j in range(l):
            s -= H[i, j] * u[j]
        if fb.size:
            for j in range(l):
                s += H[i, j] * tf[0, j]
        R[i] = s
    for k in range(m):
        s = 0.0
        for i in range(n):
            s += (Phi[k, i] + b[k, i]) * q[i]
        R[n + k] = (0.5 * s + c[k]) / (h * h)
    for j in range(l):
        g_dy = g_y = g_q = 0.0
        for i in range(n):
            g_dy += G[j, i] * dy[i]
            g_y += G[j, i] * y[i]
            g_q += G[j, i] * q[i]
        R[n + m + j] = g_dy / h + bias[j] + D * (g_y + c_s[j]) + P * (g_q - r[j])


@njit(cache=True)
def ctc_jacobian(u, lam, y, h, P, D, model, G, q, Phi, H, tf, J):
    """The full Jacobian (N, N) of :func:`ctc_residual` with respect to ``[y, lam, u]`` into ``J``.

    ``q``, ``Phi``, ``H`` and ``tf``: as :func:`ctc_residual` leaves them.
    """
    M, _, A_at, A_v, b, _, E_at, E_v, _, fb, _, _ = model
    n, m, l = M.shape[0], b.shape[0], u.size
    N = n + m + l
    for i in range(N):
        for j in range(N):
            J[i, j] = 0.0
    for i in range(n):
        for j in range(n):
            J[i, j] = M[i, j] / h
    for z in range(A_v.size):  # + h (sum_k lam_k A_k - sum_j u_j E_j)
        J[A_at[z, 1], A_at[z, 2]] += h * lam[A_at[z, 0]] * A_v[z]
    for z in range(E_v.size):  # (E_j + 2 W_j q)[i, a]; e has none
        if E_at[z, 2] >= 0:
            J[E_at[z, 1], E_at[z, 2]] -= h * u[E_at[z, 0]] * _input_slope(E_at, E_v, q, z)
    if fb.size:
        _friction_jacobian(q, y, h, E_at, E_v, H, tf, J)
    for i in range(n):
        for k in range(m):
            J[i, n + k] = Phi[k, i]
            J[n + k, i] = Phi[k, i] / h
        for k in range(l):
            J[i, n + m + k] = -H[i, k]
    coef = 1.0 / h + D + P * h
    for j in range(l):
        for i in range(n):
            J[n + m + j, i] = G[j, i] * coef


@njit(cache=True)
def _friction(H, y, fb, fc, ws, tf):
    """Friction torques ``tf[0]`` and slopes ``tf[1]`` (l,) at joint rates ``w = H^T y``."""
    n, l = H.shape
    for j in range(l):
        v = 0.0
        for i in range(n):
            v += H[i, j] * y[i]
        th = np.tanh(v / ws)
        tf[0, j] = fb[j] * v + fc[j] * th
        tf[1, j] = fb[j] + fc[j] / ws * (1.0 - th * th)


@njit(cache=True)
def _friction_jacobian(q, y, h, E_at, E_v, H, tf, J):
    """``J_yy += h sum_j tau_j D_j + H diag(tau') dw/dy`` with ``dw_j/dy = (H[:, j] + h D_j^T y)^T``.

    ``D_j = E_j + 2 W_j q = dH[:, j]/dq`` (the entries of :func:`input_entries`).
    """
    n, l = H.shape
    for z in range(E_v.size):
        j, i, k = E_at[z, 0], E_at[z, 1], E_at[z, 2]
        if k < 0:  # e: no slope
            continue
        g = _input_slope(E_at, E_v, q, z)  # with W: E_j + 2 W_j q in place of E_j
        J[i, k] += h * tf[0, j] * g
        c = h * tf[1, j] * g * y[i]  # h tau'_j (E_j^T y)_k, times H[a, j] for every row a
        for a in range(n):
            J[a, k] += c * H[a, j]
    for j in range(l):
        for a in range(n):
            c = tf[1, j] * H[a, j]
            for k in range(n):
                J[a, k] += c * H[k, j]


@njit(cache=True)
def accelerations(q, y, u, model, qdd, w):
    """Forward dynamics ``qdd`` (n,) of ``M qdd + Phi_q^T lam = Q + H u``, ``Phi_q qdd = -Phi_q' y``.

    ``w = (Phi (m, n), H (n, l), W (n, m), S (m, m), f (n,), rhs (m,), piv (m,))``
    are work arrays.  Returns False if ``Phi_q M^-1 Phi_q^T`` is singular.
    """
    _, M_inv, A_at, A_v, b, _, E_at, E_v, Q, fb, fc, ws = model
    Phi, H, W, S, f, rhs, piv = w
    n, m, l = q.size, b.shape[0], u.size
    phi_q(A_at, A_v, b, q, Phi)
    input_matrix(E_at, E_v, q, H)
    for i in range(n):
        s = Q[i]
        for j in range(l):
            s += H[i, j] * u[j]
        f[i] = s
    for j in range(fb.size):  # f -= H tau(H^T y)
        v = 0.0
        for i in range(n):
            v += H[i, j] * y[i]
        tau = fb[j] * v + fc[j] * np.tanh(v / ws)
        for i in range(n):
            f[i] -= H[i, j] * tau
    for i in range(n):  # a0 = M^-1 f into qdd
        s = 0.0
        for j in range(n):
            s += M_inv[i, j] * f[j]
        qdd[i] = s
    for k in range(m):
        s = 0.0  # Phi a0 (+ y^T A_k y below)
        for i in range(n):
            s += Phi[k, i] * qdd[i]
        rhs[k] = s
    for z in range(A_v.size):
        rhs[A_at[z, 0]] += y[A_at[z, 1]] * A_v[z] * y[A_at[z, 2]]
    if not _mass_weighted_solve(Phi, M_inv, W, S, rhs, piv):
        return False
    for i in range(n):
        s = qdd[i]
        for k in range(m):
            s -= W[i, k] * rhs[k]
        qdd[i] = s
    return True


@njit(cache=True)
def project(q, y, model, iterations, w):
    """Mass-weighted projection onto ``phi = 0``, ``Phi_q y = 0`` in place (:func:`dynamics.plant.project`)."""
    _, M_inv, A_at, A_v, b, c = model[:6]
    Phi, _, W, S, _, rhs, piv = w
    n, m = q.size, b.shape[0]
    for it in range(iterations + 1):
        phi_q(A_at, A_v, b, q, Phi)
        if it == iterations:
            break
        big = 0.0
        for k in range(m):
            s = 0.0
            for i in range(n):
                s += (Phi[k, i] + b[k, i]) * q[i]
            rhs[k] = 0.5 * s + c[k]
            big = max(big, abs(rhs[k]))
        if big < 1e-15:
            break
        if not _mass_weighted_solve(Phi, M_inv, W, S, rhs, piv):
            return False
        for i in range(n):
            for k in range(m):
                q[i] -= W[i, k] * rhs[k]
    for k in range(m):
        s = 0.0
        for i in range(n):
            s += Phi[k, i] * y[i]
        rhs[k] = s
    if not _mass_weighted_solve(Phi, M_inv, W, S, rhs, piv):
        return False
    for i in range(n):
        for k in range(m):
            y[i] -= W[i, k] * rhs[k]
    return True


@njit(cache=True)
def _mass_weighted_solve(Phi, M_inv, W, S, rhs, piv):
    """``W = M^-1 Phi^T`` and ``rhs <- (Phi W)^-1 rhs``; False if singular."""
    m, n = Phi.shape
    for i in range(n):
        for k in range(m):
            s = 0.0
            for j in range(n):
                s += M_inv[i, j] * Phi[k, j]
            W[i, k] = s
    for k in range(m):
        for j in range(m):
            s = 0.0
            for i in range(n):
                s += Phi[k, i] * W[i, j]
            S[k, j] = s
    if not lu_factor(S, m, piv):
        return False
    lu_apply(S, m, piv, rhs)
    return True


@njit(cache=True)
def plant_step(q, y, u, dt, substeps, model, iterations, rk, w):
    """RK4 substeps with projection, ``(q, y)`` advanced in place (see :class:`dynamics.plant.Plant`).

    ``rk`` (9, n) holds the stages; ``w`` the work arrays of
    :func:`accelerations`.  Returns False on a singular projection or
    dynamics matrix.
    """
    n = q.size
    dt = dt / substeps
    a1, a2, a3, a4, q2, y2, q3, y3, q4 = rk[0], rk[1], rk[2], rk[3], rk[4], rk[5], rk[6], rk[7], rk[8]
    ok = True
    for _ in range(substeps):
        ok &= accelerations(q, y, u, model, a1, w)
        for i in range(n):
            q2[i] = q[i] + 0.5 * dt * y[i]
            y2[i] = y[i] + 0.5 * dt * a1[i]
        ok &= accelerations(q2, y2, u, model, a2, w)
        for i in range(n):
            q3[i] = q[i] + 0.5 * dt * y2[i]
            y3[i] = y[i] + 0.5 * dt * a2[i]
        ok &= accelerations(q3, y3, u, model, a3, w)
        for i in range(n):
            q4[i] = q[i] + dt * y3[i]
            q2[i] = y[i] + dt * a3[i]  # y4 (q2 is free again)
        ok &= accelerations(q4, q2, u, model, a4, w)
        for i in range(n):
            q[i] = q[i] + dt / 6 * (y[i] + 2 * y2[i] + 2 * y3[i] + q2[i])
            y[i] = y[i] + dt / 6 * (a1[i] + 2 * a2[i] + 2 * a3[i] + a4[i])
        ok &= project(q, y, model, iterations, w)
    return ok
