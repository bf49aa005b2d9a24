"""An orthonormal basis of the tangent space of the state manifold, without an SVD (numba).

The state manifold of a natural-coordinate model is ``{phi(q) = 0, Phi_q(q) y = 0}``;
its tangent space at ``(q, y)`` is the null space of ``[[Phi, 0], [R_y, Phi]]``,
``Phi = Phi_q(q)`` (m, n) and ``R_y = d(Phi_q y)/dq`` (m, n).  With ``N_q``
(n, p), p = n - m, an orthonormal basis of the null space of ``Phi`` and
``Phi^+`` its pseudo-inverse, every tangent vector is
``(N_q a, N_q c - Phi^+ R_y N_q a)``, so the columns of

    T = [[N_q L^{-T}, 0], [X L^{-T}, N_q]],   X = -Phi^+ R_y N_q,   L L^T = I + X^T X

are an orthonormal basis (2n, 2p): the two blocks are orthogonal because the
columns of ``Phi^+`` lie in the row space of ``Phi``, orthogonal to ``N_q``.
``N_q`` and ``Phi^+`` come from one Householder QR of ``Phi^T``: a few
microseconds per state where an SVD of the (2m, 2n) matrix took tens.
Any orthonormal basis serves: the offline optimum's QP does not depend on it.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _householder(Phi):
    """``(Q, R1)``: ``Q`` (n, n) orthogonal, ``R1`` (m, m) upper triangular, ``Phi^T = Q[:, :m] R1``."""
    m, n = Phi.shape
    A = np.ascontiguousarray(Phi.T)
    V = np.zeros((m, n))
    scale = np.zeros(m)
    for j in range(m):
        norm = np.sqrt(np.sum(A[j:, j] ** 2))
        beta = -norm if A[j, j] >= 0.0 else norm
        V[j, j:] = A[j:, j]
        V[j, j] -= beta
        vv = np.sum(V[j, j:] ** 2)
        if vv > 0.0:
            scale[j] = 2.0 / vv
            for c in range(j, m):
                A[j:, c] -= scale[j] * np.dot(V[j, j:], A[j:, c]) * V[j, j:]
    Q = np.eye(n)
    for j in range(m - 1, -1, -1):
        for c in range(n):
            Q[j:, c] -= scale[j] * np.dot(V[j, j:], Q[j:, c]) * V[j, j:]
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
    Nq = np.ascontiguousarray(Q[:, m:])
    # X = -Phi^+ R_y Nq, Phi^+ = Q1 R1^{-T}: forward substitution with R1^T
    Y = R_y @ Nq
    for i in range(m):
        for k in range(i):
            Y[i] -= R1[k, i] * Y[k]
        Y[i] /= R1[i, i]
    X = -(np.ascontiguousarray(Q[:, :m]) @ Y)
    L = np.linalg.cholesky(np.eye(p) + X.T @ X)
    T = np.zeros((2 * n, 2 * p))
    T[:n, :p] = Nq
    T[n:, :p] = X
    for c in range(p):  # the first block times L^{-T}: column c minus its part along columns < c, over L[c, c]
        for k in range(c):
            T[:, c] -= L[c, k] * T[:, k]
        T[:, c] /= L[c, c]
    T[n:, p:] = Nq
    return T
