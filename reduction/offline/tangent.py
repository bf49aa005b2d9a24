"""An orthonormal basis of the tangent space of the state manifold, without an SVD (numba).

The state manifold of a natural-coordinate model is ``{phi(q) = 0, Phi_q(q) y = 0}``;
its tangent space at ``(q, y)`` is the null space of ``[[Phi, 0], [R_y, Phi]]``,
``Phi = Phi_q(q)`` (m, n) and ``R_y = d(Phi_q y)/dq`` (m, n).  With ``N_q``
(n, p), p = n - m, an orthonormal basis of the null space of ``Phi`` and
``Phi^+`` its pseudo-inverse, every tangent vector is
``(N_q a, N_q c - Phi^+ R_y N_q a)``, so the columns of

    T = [[N_q L^{-T}, 0], [X L^{-T}, N_q]],   X = -Phi^+ R_y N_q,   L L^T = I + X^T X

(``L^{-T}``: Gram-Schmidt on the columns of ``[N_q; X]``) are an orthonormal
basis (2n, 2p): the two blocks are orthogonal because the columns of
``Phi^+`` lie in the row space of ``Phi``, orthogonal to ``N_q``.
``N_q`` and ``Phi^+`` come from one Householder QR of ``Phi^T``: a few
microseconds per state where an SVD of the (2m, 2n) matrix took tens.
Any orthonormal basis serves: the offline optimum's QP does not depend on it.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _reflect(v, scale, X, j):
    """``X[j:] <- (I - scale v v^T) X[j:]`` for the Householder vector ``v = V[j, j:]``."""
    n, p = X.shape
    for c in range(p):
        s = 0.0
        for i in range(j, n):
            s += v[i] * X[i, c]
        s *= scale
        for i in range(j, n):
            X[i, c] -= s * v[i]


@njit(cache=True)
def _householder(Phi):
    """``(Q, R1)``: ``Q`` (n, n) orthogonal, ``R1`` (m, m) upper triangular, ``Phi^T = Q[:, :m] R1``."""
    m, n = Phi.shape
    A = np.ascontiguousarray(Phi.T)
    V = np.zeros((m, n))
    scale = np.zeros(m)
    for j in range(m):
        norm = 0.0
        for i in range(j, n):
            norm += A[i, j] ** 2
        norm = np.sqrt(norm)
        beta = -norm if A[j, j] >= 0.0 else norm
        vv = 0.0
        for i in range(j, n):
            V[j, i] = A[i, j] - (beta if i == j else 0.0)
            vv += V[j, i] ** 2
        if vv > 0.0:
            scale[j] = 2.0 / vv
            _reflect(V[j], scale[j], A, j)
    Q = np.eye(n)
    for j in range(m - 1, -1, -1):
        _reflect(V[j], scale[j], Q, j)
    return Q, np.triu(A[:m, :m])


@njit(cache=True)
def basis(Phi, R_y):
    """Orthonormal basis (2n, 2(n - m)) of the null space of ``[[Phi, 0], [R_y, Phi]]`` (see the module text).

    Parameters
    ----------
    Phi : ndarray, shape (m, n)
        Constraint Jacobian, full row rank.
    R_y : ndarray, shape (m, n)
        ``d(Phi_q y)/dq``.
    """
    m, n = Phi.shape
    p = n - m
    Q, R1 = _householder(Phi)
    T = np.zeros((2 * n, 2 * p))
    for i in range(n):
        for c in range(p):
            T[i, c] = T[n + i, p + c] = Q[i, m + c]
    # X = -Phi^+ R_y Nq, Phi^+ = Q1 R1^{-T}: Y = R1^{-T} R_y Nq by forward substitution, X = -Q1 Y
    Y = np.zeros((m, p))
    for i in range(m):
        for c in range(p):
            s = 0.0
            for j in range(n):
                s += R_y[i, j] * T[j, c]
            for k in range(i):
                s -= R1[k, i] * Y[k, c]
            Y[i, c] = s / R1[i, i]
    for i in range(n):
        for c in range(p):
            s = 0.0
            for k in range(m):
                s -= Q[i, k] * Y[k, c]
            T[n + i, c] = s
    # the first block times L^{-T}, L L^T its Gram matrix I + X^T X: Gram-Schmidt on its p columns
    for c in range(p):
        for k in range(c):
            s = 0.0
            for i in range(2 * n):
                s += T[i, k] * T[i, c]
            for i in range(2 * n):
                T[i, c] -= s * T[i, k]
        s = 0.0
        for i in range(2 * n):
            s += T[i, c] ** 2
        s = np.sqrt(s)
        for i in range(2 * n):
            T[i, c] /= s
    return T
