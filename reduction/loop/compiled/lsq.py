"""Small dense least squares and box QPs, compiled (numba), for the strategy kernels.

* :func:`min_norm_lstsq`: minimum-norm least squares by a one-sided Jacobi
  SVD (as :func:`numpy.linalg.lstsq` with its default cut-off);
* :func:`singular_values` (for :func:`numpy.linalg.cond`);
* :func:`box_qp`: ``min 1/2 x^T P x + q^T x`` over a box, exact (primal
  active set), for positive definite ``P``.

Loops instead of NumPy's linear algebra: they compile in seconds where
``numpy.linalg`` under numba takes tens, and allocate little.
``tests/reduction/test_engines.py`` checks the strategies built on them
against the Python ones; ``tests/reduction/test_lsq_kernels.py`` each
against NumPy and the QP backends.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import lu_apply, lu_factor
from dynamics.tolerances import KKT_TOL


@njit(cache=True)
def gram(B, w):
    """``B^T W B`` (l, l)."""
    k, l = B.shape
    out = np.zeros((l, l))
    for i in range(l):
        for j in range(l):
            s = 0.0
            for r in range(k):
                s += B[r, i] * w[r] * B[r, j]
            out[i, j] = s
    return out


@njit(cache=True)
def matvec(A, x, x0):
    """``A (x - x0)``."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(x.size):
            s += A[i, j] * (x[j] - x0[j])
        out[i] = s
    return out


@njit(cache=True)
def absmax(x):
    m = 0.0
    for v in x:
        m = max(m, abs(v))
    return m


@njit(cache=True)
def _jacobi(A):
    """One-sided Jacobi SVD of ``A`` (k, f): ``(U Sigma (k, f), V (f, f))`` with orthogonal columns of ``U Sigma``."""
    k, f = A.shape
    U, V = A.copy(), np.eye(f)
    for _ in range(60):
        rotated = False
        for i in range(f - 1):
            for j in range(i + 1, f):
                a = b = g = 0.0
                for r in range(k):
                    a += U[r, i] * U[r, i]
                    b += U[r, j] * U[r, j]
                    g += U[r, i] * U[r, j]
                if g == 0.0 or abs(g) <= 1e-15 * np.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for r in range(k):
                    x, y = U[r, i], U[r, j]
                    U[r, i], U[r, j] = c * x - s * y, s * x + c * y
                for r in range(f):
                    x, y = V[r, i], V[r, j]
                    V[r, i], V[r, j] = c * x - s * y, s * x + c * y
        if not rotated:
            break
    return U, V


@njit(cache=True)
def singular_values(A):
    """Singular values (f,) of ``A`` (k, f), unsorted."""
    return np.sqrt(_column_norms2(_jacobi(A)[0]))


@njit(cache=True)
def _column_norms2(U):
    k, f = U.shape
    out = np.zeros(f)
    for i in range(f):
        for r in range(k):
            out[i] += U[r, i] * U[r, i]
    return out


@njit(cache=True)
def min_norm_lstsq(A, b, rcond):
    """Minimum-norm least-squares solution (f,) of ``A x = b``, as :func:`numpy.linalg.lstsq`.

    Singular values below ``rcond`` times the largest count as zero.
    """
    U, V = _jacobi(A)
    k, f = A.shape
    sigma2 = _column_norms2(U)
    cut = rcond * rcond * sigma2.max()
    x = np.zeros(f)
    for i in range(f):
        if sigma2[i] > cut and sigma2[i] > 0:
            coef = 0.0
            for r in range(k):
                coef += U[r, i] * b[r]
            coef /= sigma2[i]
            for r in range(f):
                x[r] += coef * V[r, i]
    return x


@njit(cache=True)
def box_qp(P, q, lb, ub):
    """``argmin 1/2 x^T P x + q^T x`` s.t. ``lb <= x <= ub`` for positive definite ``P`` (k, k).

    Primal active set from the clipped unconstrained minimiser: each
    iteration solves the equality-constrained problem on the free entries; a
    step that leaves the box stops at the first bound and adds it; at a
    feasible point the bound multipliers (``g_j`` at a lower bound, ``-g_j``
    at an upper one, ``g = P x + q``) release the most negative one, or the
    KKT point is reached.  Entries with ``lb = ub`` are never released.
    Returns an empty array if the iteration limit or a singular ``P_FF``
    stops it.
    """
    k = q.size
    work, piv = np.empty((k, k)), np.empty(k, dtype=np.int64)
    at, pinned = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_)
    for j in range(k):
        at[j] = pinned[j] = lb[j] >= ub[j]
    x = _free_minimiser(P, q, at, lb, work, piv)
    if x.size == 0:
        x = np.zeros(k)
    for j in range(k):
        if x[j] <= lb[j] or x[j] >= ub[j]:
            x[j] = min(max(x[j], lb[j]), ub[j])
            at[j] = True
    for _ in range(10 * k + 20):
        target = _free_minimiser(P, q, at, x, work, piv)
        if target.size == 0:
            return target
        alpha, block, bound = 1.0, -1, 0.0
        for j in range(k):
            p = target[j] - x[j]
            if not at[j] and (target[j] > ub[j] or target[j] < lb[j]):
                a = ((ub[j] if p > 0 else lb[j]) - x[j]) / p
                if a < alpha:
                    alpha, block, bound = a, j, (ub[j] if p > 0 else lb[j])
        if block >= 0:
            for j in range(k):
                if not at[j]:
                    x[j] = min(max(x[j] + alpha * (target[j] - x[j]), lb[j]), ub[j])
            x[block] = bound
            at[block] = True
            continue
        x = target
        g = matvec(P, x, np.zeros(k))
        for j in range(k):
            g[j] += q[j]
        j_min, mu_min = -1, np.inf
        for j in range(k):
            if at[j] and not pinned[j]:
                mu = g[j] if x[j] <= lb[j] else -g[j]
                if mu < mu_min:
                    j_min, mu_min = j, mu
        if j_min < 0 or mu_min >= -KKT_TOL * (1.0 + absmax(g)):
            return x
        at[j_min] = False
    return np.empty(0)


@njit(cache=True)
def _free_minimiser(P, q, at, x, work, piv):
    """``x`` with its free entries (not ``at``) minimising the QP, the others kept; empty if ``P_FF`` is singular."""
    k = q.size
    free, f = np.empty(k, dtype=np.int64), 0
    for j in range(k):
        if not at[j]:
            free[f] = j
            f += 1
    out = x.copy()
    if f == 0:
        return out
    rhs = np.empty(f)
    for a in range(f):
        i = free[a]
        s = -q[i]
        for j in range(k):
            if at[j]:
                s -= P[i, j] * x[j]
        rhs[a] = s
        for b in range(f):
            work[a, b] = P[i, free[b]]
    if not lu_factor(work, f, piv):
        return np.empty(0)
    lu_apply(work, f, piv, rhs)
    for a in range(f):
        out[free[a]] = rhs[a]
    return out


@njit(cache=True)
def scatter_free(held, x, out):
    """``out[F] = x`` for the free entries F (not ``held``), in order; the held ones kept."""
    c = 0
    for j in range(held.size):
        if not held[j]:
            out[j] = x[c]
            c += 1
