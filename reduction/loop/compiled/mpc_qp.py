"""``mpc``'s box QP compiled (numba): the warm-started primal active set and its Cholesky solves.

The kernel of :func:`reduction.mpc_model.box_qp_active_set`, its NumPy
reference, operation for operation: from the feasible start, the variables at
a bound form the working set; the free ones minimise the QP with the working
set at its bounds (a Cholesky solve of ``P_FF``, whose factor is updated as
the working set changes by one entry, O(f^2), instead of factored anew, O(f^3):
:func:`factor_append` and :func:`factor_delete`); a step that leaves the box
stops at the first bound and adds it; at a feasible point the bound
multiplier ``lam_j`` (``g_j`` at a lower, ``-g_j`` at an upper bound, ``g = P x
+ q``) most negative is released, until none is below
``-1e-12 (1 + max |q|)``: the KKT point, the exact optimum of the strictly
convex QP.  ``tests/reduction/test_mpc_kernel.py`` checks it against the
reference task by task.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Relative multiplier tolerance of the KKT test, as :func:`reduction.mpc_model.box_qp_active_set`.
MULTIPLIER_TOL = 1e-12


@njit(cache=True)
def factor(P, free, f, L):
    """Cholesky factor ``L`` (lower, first f rows and columns) of ``P[free, free]``; False if not positive definite."""
    for a in range(f):
        if not factor_row(P, free, a, free[a], L):
            return False
    return True


@njit(cache=True)
def factor_row(P, free, a, j, L):
    """Row a of the factor for entry j after the entries ``free[:a]``; sets ``free[a] = j``; False if not pos. def."""
    for b in range(a):
        s = P[j, free[b]]
        for c in range(b):
            s -= L[a, c] * L[b, c]
        L[a, b] = s / L[b, b]
    s = P[j, j]
    for c in range(a):
        s -= L[a, c] * L[a, c]
    if not s > 0.0:
        return False
    L[a, a] = np.sqrt(s)
    free[a] = j
    return True


@njit(cache=True)
def factor_append(P, free, f, j, L):
    """Append entry j to the f free ones: the factor's new last row (O(f^2)); False if not positive definite."""
    return factor_row(P, free, f, j, L)


@njit(cache=True)
def factor_delete(free, f, pos, L):
    """Remove the free entry at position ``pos`` of the f: drop its row, restore the triangle by Givens rotations."""
    for a in range(pos, f - 1):
        free[a] = free[a + 1]
        for c in range(a + 2):
            L[a, c] = L[a + 1, c]
    for a in range(pos, f - 1):  # zero L[a, a + 1] by rotating columns a and a + 1
        x, y = L[a, a], L[a, a + 1]
        r = np.hypot(x, y)
        c, s = x / r, y / r
        for i in range(a, f - 1):
            u, v = L[i, a], L[i, a + 1]
            L[i, a] = c * u + s * v
            L[i, a + 1] = c * v - s * u


@njit(cache=True)
def factor_solve(L, f, rhs):
    """Solve ``L L^T z = rhs`` (first f entries) in place."""
    for a in range(f):
        s = rhs[a]
        for c in range(a):
            s -= L[a, c] * rhs[c]
        rhs[a] = s / L[a, a]
    for a in range(f - 1, -1, -1):
        s = rhs[a]
        for c in range(a + 1, f):
            s -= L[c, a] * rhs[c]
        rhs[a] = s / L[a, a]


@njit(cache=True)
def box_qp_active_set(P, q, lb, ub, x0, max_iter, x, L):
    """``argmin 1/2 x^T P x + q^T x`` over ``lb <= x <= ub`` from the warm start ``x0`` (k,), into ``x``.

    Parameters
    ----------
    P : ndarray, shape (k, k)
        Positive definite.
    q, lb, ub, x0 : ndarray, shape (k,)
    max_iter : int
        Iteration cap.
    x : ndarray, shape (k,)
        Receives the solution.
    L : ndarray, shape (k, k)
        Work for the Cholesky factor of ``P_FF``.

    Returns
    -------
    bool
        False where the cap, a factor that is not positive definite or a
        non-finite point stopped it (:func:`reduction.mpc_model.box_qp_active_set`'s None).
    """
    k = q.size
    held, at_up = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_)
    free, rhs, target = np.empty(k, dtype=np.int64), np.empty(k), np.empty(k)
    scale, f = 0.0, 0
    for j in range(k):
        x[j] = min(max(x0[j], lb[j]), ub[j])
        at_up[j] = x[j] >= ub[j]
        held[j] = at_up[j] or x[j] <= lb[j]
        scale = max(scale, abs(q[j]))
        if not held[j]:
            free[f] = j
            f += 1
    scale += 1.0
    if not factor(P, free, f, L):
        return False
    for _ in range(max_iter):
        for j in range(k):
            target[j] = x[j]
        for a in range(f):
            i, s = free[a], -q[free[a]]
            for j in range(k):
                if held[j]:
                    s -= P[i, j] * x[j]
            rhs[a] = s
        factor_solve(L, f, rhs)
        room_a, room = -1, np.inf
        for a in range(f):
            j = free[a]
            target[j] = rhs[a]
            p = target[j] - x[j]
            if p != 0.0:
                r = (ub[j] - x[j]) / p if p > 0 else (lb[j] - x[j]) / p
                if r < room or (r == room and j < free[room_a]):  # the first entry of the least room
                    room_a, room = a, r
        if room_a >= 0 and room < 1.0:
            j_in = free[room_a]
            alpha, up = max(room, 0.0), target[j_in] > x[j_in]
            for a in range(f):
                j = free[a]
                x[j] = x[j] + alpha * (target[j] - x[j])
            x[j_in] = ub[j_in] if up else lb[j_in]
            held[j_in], at_up[j_in] = True, up
            factor_delete(free, f, room_a, L)
            f -= 1
            continue
        for j in range(k):
            x[j] = target[j]
        j_min, lam_min = -1, np.inf
        for j in range(k):
            if held[j]:
                g = q[j]
                for c in range(k):
                    g += P[j, c] * x[c]
                lam = -g if at_up[j] else g
                if lam < lam_min:
                    j_min, lam_min = j, lam
        if j_min < 0 or lam_min >= -MULTIPLIER_TOL * scale:
            for j in range(k):
                if not np.isfinite(x[j]):
                    return False
            return True
        held[j_min] = False
        if not factor_append(P, free, f, j_min, L):
            return False
        f += 1
    return False
