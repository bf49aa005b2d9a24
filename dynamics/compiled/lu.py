"""A small dense LU with partial pivoting, compiled (numba), for the compiled closed loop.

LAPACK ``getrf``'s pivoting (the largest entry of the column; an exactly
zero pivot is a singular matrix), in place, without allocation.  Pure
linear algebra: the strategy kernels use it too.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def lu_factor(J, N, piv):
    """LU of ``J[:N, :N]`` in place, row swaps in ``piv``; False if a pivot is exactly zero."""
    for k in range(N):
        p, big = k, abs(J[k, k])
        for i in range(k + 1, N):
            if abs(J[i, k]) > big:
                p, big = i, abs(J[i, k])
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for j in range(N):
                J[k, j], J[p, j] = J[p, j], J[k, j]
        inv = 1.0 / J[k, k]
        for i in range(k + 1, N):
            f = J[i, k] * inv
            J[i, k] = f
            if f != 0.0:
                for j in range(k + 1, N):
                    J[i, j] -= f * J[k, j]
    return True


@njit(cache=True)
def lu_apply(J, N, piv, x):
    """Solve with the factors of :func:`lu_factor`: ``x[:N]`` is overwritten by the solution."""
    for k in range(N):
        p = piv[k]
        if p != k:
            x[k], x[p] = x[p], x[k]
    for i in range(N):
        s = x[i]
        for j in range(i):
            s -= J[i, j] * x[j]
        x[i] = s
    for i in range(N - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, N):
            s -= J[i, j] * x[j]
        x[i] = s / J[i, i]
