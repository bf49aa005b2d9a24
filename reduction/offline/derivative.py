"""Forward-mode derivative of the plant step of a natural-coordinate model (numba).

:func:`step_jvp` runs the operations of :func:`dynamics.compiled.kernels.plant_step`
(RK4 substeps, each ending with the mass-weighted projection) together with
their derivatives along ``d`` directions ``(Dq, Dy, Du)`` (n, d), (n, d), (l, d),
differentiated by hand.  The matrices are tiny (n ~ 6, m ~ 4, d ~ 6), so the
products and the solves with ``S = Phi M^{-1} Phi^T`` (symmetric positive
definite: one Cholesky factor serves the value and its derivative) are plain
loops: a BLAS or LAPACK call per product costs more than the product.
The values it returns are the plant step's up to round-off (the summation
order differs); the offline optimum uses only the derivatives, along the
rollout of :func:`dynamics.compiled.kernels.plant_step` itself.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import input_matrix_dense as _input_matrix
from dynamics.compiled import phi_q_dense as _phi_q


@njit(cache=True)
def mm(A, B):
    """``A B``."""
    n, p, k = A.shape[0], B.shape[1], A.shape[1]
    C = np.zeros((n, p))
    for i in range(n):
        for m in range(k):
            a = A[i, m]
            for j in range(p):
                C[i, j] += a * B[m, j]
    return C


@njit(cache=True)
def mtm(A, B):
    """``A^T B``."""
    n, p, k = A.shape[1], B.shape[1], A.shape[0]
    C = np.zeros((n, p))
    for m in range(k):
        for i in range(n):
            a = A[m, i]
            for j in range(p):
                C[i, j] += a * B[m, j]
    return C


@njit(cache=True)
def _mmt(A, B):
    """``A B^T``."""
    n, p, k = A.shape[0], B.shape[0], A.shape[1]
    C = np.zeros((n, p))
    for i in range(n):
        for j in range(p):
            s = 0.0
            for m in range(k):
                s += A[i, m] * B[j, m]
            C[i, j] = s
    return C


@njit(cache=True)
def _mv(A, x):
    """``A x``."""
    n, k = A.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for m in range(k):
            s += A[i, m] * x[m]
        out[i] = s
    return out


@njit(cache=True)
def rows(A, v):
    """``R`` (m, n) with ``R[k] = A_k v``."""
    m, n = A.shape[0], A.shape[1]
    R = np.empty((m, n))
    for k in range(m):
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += A[k, i, j] * v[j]
            R[k, i] = s
    return R


@njit(cache=True)
def _combine(A, w):
    """``sum_k w_k A_k`` (n, n)."""
    K = np.zeros((A.shape[1], A.shape[2]))
    for k in range(A.shape[0]):
        for i in range(A.shape[1]):
            for j in range(A.shape[2]):
                K[i, j] += w[k] * A[k, i, j]
    return K


@njit(cache=True)
def _spd_factor(S):
    """Lower Cholesky factor of the small symmetric positive definite ``S``."""
    m = S.shape[0]
    L = np.zeros((m, m))
    for j in range(m):
        d = S[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, m):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L


@njit(cache=True)
def _spd_solve(L, B):
    """``(L L^T)^{-1} B`` for ``B`` (m, d), by two triangular substitutions."""
    m, d = B.shape
    X = B.copy()
    for c in range(d):
        for i in range(m):
            s = X[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(m - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, m):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@njit(cache=True)
def _spd_solve_vec(L, b):
    """``(L L^T)^{-1} b`` for ``b`` (m,)."""
    return _spd_solve(L, b.reshape(b.size, 1))[:, 0]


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
    W = _mmt(M_inv, Phi)
    Ls = _spd_factor(mm(Phi, W))
    a0 = _mv(M_inv, Q + _mv(H, u))
    Ry = rows(A, y)
    lam = _spd_solve_vec(Ls, _mv(Phi, a0) + _mv(Ry, y))
    a = a0 - _mv(W, lam)
    g = mm(H, Du) + mm(_combine(E, u) - _combine(A, lam), Dq)
    Dlam = _spd_solve(Ls, mm(rows(A, a), Dq) + 2.0 * mm(Ry, Dy) + mtm(W, g))
    return a, mm(M_inv, g) - mm(W, Dlam)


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
            phi[k] = 0.5 * np.sum((Phi[k] + b[k]) * q) + c[k]
        if it > 0 and np.max(np.abs(phi)) < 1e-15:
            break
        W = _mmt(M_inv, Phi)
        Ls = _spd_factor(mm(Phi, W))
        mu = _spd_solve_vec(Ls, phi)
        LDq = mm(_combine(A, mu), Dq)
        dmu = _spd_solve(Ls, mm(Phi, Dq) - mm(rows(A, _mv(W, mu)), Dq) - mtm(W, LDq))
        Dq = Dq - mm(M_inv, LDq) - mm(W, dmu)
        q = q - _mv(W, mu)
    Phi = _phi_q(A, b, q)
    W = _mmt(M_inv, Phi)
    Ls = _spd_factor(mm(Phi, W))
    nu = _spd_solve_vec(Ls, _mv(Phi, y))
    LDq = mm(_combine(A, nu), Dq)
    dnu = _spd_solve(Ls, mm(rows(A, y), Dq) + mm(Phi, Dy) - mm(rows(A, _mv(W, nu)), Dq) - mtm(W, LDq))
    Dy = Dy - mm(M_inv, LDq) - mm(W, dnu)
    return q, y - _mv(W, nu), Dq, Dy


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
