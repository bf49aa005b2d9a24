"""``mpc``'s box QP compiled (numba): the warm-started primal active set and its Cholesky solves.

The kernel of :func:`reduction.mpc_model.box_qp_active_set`, its NumPy
reference, operation for operation: from the feasible start, the variables at
a bound form the working set; the free ones minimise the QP with the working
set at its bounds (a Cholesky solve of ``P_FF``); a step that leaves the box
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
def cholesky_solve(P, free, f, rhs, L):
    """Solve ``P[free, free] z = rhs`` (f,) in place by Cholesky into ``L`` (>= f, f); False if not pos. definite."""
    for a in range(f):
        ia = free[a]
        for b in range(a + 1):
            s = P[ia, free[b]]
            for c in range(b):
                s -= L[a, c] * L[b, c]
            if a == b:
                if not s > 0.0:
                    return False
                L[a, a] = np.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    for a in range(f):  # L z' = rhs
        s = rhs[a]
        for c in range(a):
            s -= L[a, c] * rhs[c]
        rhs[a] = s / L[a, a]
    for a in range(f - 1, -1, -1):  # L^T z = z'
        s = rhs[a]
        for c in range(a + 1, f):
            s -= L[c, a] * rhs[c]
        rhs[a] = s / L[a, a]
    return True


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
        Work for the Cholesky factors.

    Returns
    -------
    bool
        False where the cap, a factor that is not positive definite or a
        non-finite point stopped it (:func:`reduction.mpc_model.box_qp_active_set`'s None).
    """
    k = q.size
    held, at_up = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_)
    free, rhs, target = np.empty(k, dtype=np.int64), np.empty(k), np.empty(k)
    scale = 0.0
    for j in range(k):
        x[j] = min(max(x0[j], lb[j]), ub[j])
        at_up[j] = x[j] >= ub[j]
        held[j] = at_up[j] or x[j] <= lb[j]
        scale = max(scale, abs(q[j]))
    scale += 1.0
    for _ in range(max_iter):
        f = 0
        for j in range(k):
            target[j] = x[j]
            if not held[j]:
                free[f] = j
                f += 1
        if f:
            for a in range(f):
                i, s = free[a], -q[free[a]]
                for j in range(k):
                    if held[j]:
                        s -= P[i, j] * x[j]
                rhs[a] = s
            if not cholesky_solve(P, free, f, rhs, L):
                return False
            for a in range(f):
                target[free[a]] = rhs[a]
        room_j, room = -1, np.inf
        for a in range(f):
            j = free[a]
            p = target[j] - x[j]
            if p != 0.0:
                r = (ub[j] - x[j]) / p if p > 0 else (lb[j] - x[j]) / p
                if r < room:
                    room_j, room = j, r
        if room_j >= 0 and room < 1.0:
            alpha, up = max(room, 0.0), target[room_j] > x[room_j]
            for a in range(f):
                j = free[a]
                x[j] = x[j] + alpha * (target[j] - x[j])
            x[room_j] = ub[room_j] if up else lb[room_j]
            held[room_j] = True
            at_up[room_j] = up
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
    return False
