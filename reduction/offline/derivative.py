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
from dynamics.compiled import quadratic_jacobian_dense as _add_quadratic_jacobian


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
def _axpy(X, alpha, Y):
    """``X + alpha Y`` (one new array)."""
    out = np.empty_like(X)
    Xf, Yf, of = X.reshape(X.size), Y.reshape(Y.size), out.reshape(out.size)
    for i in range(of.size):
        of[i] = Xf[i] + alpha * Yf[i]
    return out


@njit(cache=True)
def _rk4(X, w, K1, K2, K3, K4):
    """``X + w (K1 + 2 K2 + 2 K3 + K4)`` (one new array)."""
    out = np.empty_like(X)
    Xf, of = X.reshape(X.size), out.reshape(out.size)
    f1, f2, f3, f4 = K1.reshape(X.size), K2.reshape(X.size), K3.reshape(X.size), K4.reshape(X.size)
    for i in range(of.size):
        of[i] = Xf[i] + w * (f1[i] + 2.0 * f2[i] + 2.0 * f3[i] + f4[i])
    return out


@njit(cache=True)
def _mass_weighted(M_inv, Phi):
    """``W = M^{-1} Phi^T`` and the Cholesky factor of ``S = Phi W``."""
    W = _mmt(M_inv, Phi)
    return W, _spd_factor(mm(Phi, W))


@njit(cache=True)
def _acc_jvp(q, y, u, Dq, Dy, Du, M_inv, A, b, E, Q, W_at, W_v):
    """Accelerations ``a`` of the plant and their derivatives ``Da`` along directions (n, d).

    ``M a + Phi^T lam = Q + H(q) u``, ``Phi a = -gamma``, ``gamma_k = y^T A_k y``.
    With ``g = H Du + (sum_j u_j (E_j + 2 W_j q) - sum_k lam_k A_k) Dq``:
    ``Dlam = S^{-1} (R_a Dq + 2 R_y Dy + W^T g)``, ``Da = M^{-1} g - W Dlam``,
    ``W = M^{-1} Phi^T``, ``S = Phi W``, ``R_v[k] = (A_k v)^T``.
    """
    n, m = q.size, b.shape[0]
    Phi = _phi_q(A, b, q)
    H = _input_matrix(E, W_at, W_v, q)
    W, Ls = _mass_weighted(M_inv, Phi)
    a = _mv(M_inv, Q + _mv(H, u))  # a0, then a
    Ry = rows(A, y)
    lam = _spd_solve_vec(Ls, _mv(Phi, a) + _mv(Ry, y))
    for i in range(n):
        for k in range(m):
            a[i] -= W[i, k] * lam[k]
    Kc = _combine(E, u)
    _add_quadratic_jacobian(W_at, W_v, u, q, 1.0, Kc)
    for k in range(m):
        for i in range(n):
            for j in range(n):
                Kc[i, j] -= lam[k] * A[k, i, j]
    g = mm(H, Du) + mm(Kc, Dq)
    R = mm(rows(A, a), Dq)
    R += 2.0 * mm(Ry, Dy) + mtm(W, g)
    return a, mm(M_inv, g) - mm(W, _spd_solve(Ls, R))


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
        W, Ls = _mass_weighted(M_inv, Phi)
        mu = _spd_solve_vec(Ls, phi)
        Wmu = _mv(W, mu)
        LDq = mm(_combine(A, mu), Dq)
        dmu = _spd_solve(Ls, mm(Phi - rows(A, Wmu), Dq) - mtm(W, LDq))
        Dq = Dq - mm(M_inv, LDq) - mm(W, dmu)
        q = q - Wmu
    Phi = _phi_q(A, b, q)
    W, Ls = _mass_weighted(M_inv, Phi)
    nu = _spd_solve_vec(Ls, _mv(Phi, y))
    Wnu = _mv(W, nu)
    LDq = mm(_combine(A, nu), Dq)
    dnu = _spd_solve(Ls, mm(rows(A, y) - rows(A, Wnu), Dq) + mm(Phi, Dy) - mtm(W, LDq))
    Dy = Dy - mm(M_inv, LDq) - mm(W, dnu)
    return q, y - Wnu, Dq, Dy


@njit(cache=True)
def step_jvp(q, y, u, Dq, Dy, Du, dt, substeps, M_inv, A, b, c, E, Q, W_at, W_v, iterations):
    """One plant step (RK4 substeps with projection) and its derivative along (Dq, Dy, Du)."""
    dt = dt / substeps
    for _ in range(substeps):
        a1, D1 = _acc_jvp(q, y, u, Dq, Dy, Du, M_inv, A, b, E, Q, W_at, W_v)
        q2, y2 = _axpy(q, 0.5 * dt, y), _axpy(y, 0.5 * dt, a1)
        Dq2, Dy2 = _axpy(Dq, 0.5 * dt, Dy), _axpy(Dy, 0.5 * dt, D1)
        a2, D2 = _acc_jvp(q2, y2, u, Dq2, Dy2, Du, M_inv, A, b, E, Q, W_at, W_v)
        q3, y3 = _axpy(q, 0.5 * dt, y2), _axpy(y, 0.5 * dt, a2)
        Dq3, Dy3 = _axpy(Dq, 0.5 * dt, Dy2), _axpy(Dy, 0.5 * dt, D2)
        a3, D3 = _acc_jvp(q3, y3, u, Dq3, Dy3, Du, M_inv, A, b, E, Q, W_at, W_v)
        q4, y4 = _axpy(q, dt, y3), _axpy(y, dt, a3)
        Dq4, Dy4 = _axpy(Dq, dt, Dy3), _axpy(Dy, dt, D3)
        a4, D4 = _acc_jvp(q4, y4, u, Dq4, Dy4, Du, M_inv, A, b, E, Q, W_at, W_v)
        q, y = _rk4(q, dt / 6, y, y2, y3, y4), _rk4(y, dt / 6, a1, a2, a3, a4)
        Dq, Dy = _rk4(Dq, dt / 6, Dy, Dy2, Dy3, Dy4), _rk4(Dy, dt / 6, D1, D2, D3, D4)
        q, y, Dq, Dy = _project_jvp(q, y, Dq, Dy, M_inv, A, b, c, iterations)
    return q, y, Dq, Dy
