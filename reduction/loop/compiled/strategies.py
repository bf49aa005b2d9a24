"""The built-in per-step strategies compiled (numba), for the compiled closed loop.

Each kernel is the algorithm of its Python strategy, which stays the
reference (``tests/reduction/test_engines.py`` runs both):

========  =================================================  ==================
code      strategy                                           Python reference
========  =================================================  ==================
IGNORE    ``none`` (never asked: the loop leaves the step)   :mod:`reduction.seed`
SEED      clamp, keep rows by priority                       :mod:`reduction.seed`
ROW_PRIO  ``row-drop`` with ``mode = "priority"``            :mod:`reduction.rowdrop`
ROW_BEST  ``row-drop`` with ``mode = "best"``                :mod:`reduction.rowdrop`
WLS_AS    ``wls`` with ``form = "active-set"``               :mod:`reduction.wls`
WLS_RED   ``wls`` with ``form = "redistributed"``            :mod:`reduction.wls`
QP        ``qp`` with ``backend = "active-set"``              :mod:`reduction.qp`
========  =================================================  ==================

The codes are :mod:`reduction.kernel_call`'s: a strategy names its kernel
(:meth:`reduction.base.ReductionStrategy.kernel`).  A kernel reads the task
(:data:`~reduction.loop.compiled.records.TaskK`, ``task.held`` being what
earlier rounds held), writes the reduction into ``red``
(:data:`~reduction.loop.compiled.records.ReductionK`: ``held`` (l,),
``values`` (l,), the first ``l_c`` rows of ``S`` (l, l)) and returns
``l_c`` (or -1 when the QP method does not converge).  :func:`reduce_task`
reduces one task, for the known-answer tests of both engines
(``tests/reduction/test_known_answers.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import lu_apply, lu_factor
from dynamics.tolerances import ACTIVE_TOL, BOUND_TOL, COST_TIE, KKT_TOL, MAX_ACTIVE_SET_ITER, MAX_COND_ROWS

from ...kernel_call import IGNORE, QP, ROW_BEST, ROW_PRIO, SEED, WLS_AS, WLS_RED
from .lsq import absmax, box_qp, gram, matvec, min_norm_lstsq, scatter_free, singular_values
from .records import ReductionK

EPS = np.finfo(np.float64).eps


@njit(cache=True)
def reduce_step(call, task, red):
    """Reduce ``task`` by the kernel ``call.code`` into ``red``; returns ``l_c`` (-1: the QP failed).

    ``call.order`` (l,): the rows of ``ROW_PRIO``; ``call.rho``: the ``QP`` regularization.
    """
    held, values, S = red.held, red.values, red.S
    code = call.code
    if code == IGNORE:
        held[:] = False
        values[:] = 0.0
        return _keep_rows(np.arange(held.size), held.size, S)
    if code == SEED or code == ROW_PRIO or code == ROW_BEST:
        _clamped(task, task.u_trial, held, values)
        l_c = _count_free(held)
        rows = task.priority if code == SEED else call.order
        if code == ROW_BEST:
            rows = _best_rows(task, held, values, l_c)
        return _keep_rows(rows, l_c, S)
    if code == WLS_RED:
        _redistributed(task, held, values)
    elif code == WLS_AS:
        _active_set(task, held, values)
    elif code == QP:
        if not _qp(task, call.rho, held, values):
            return -1
    else:
        return -1
    return _wls_S(task.B, task.weights, held, S)


@njit(cache=True)
def reduce_task(call, task):
    """One task reduced: ``(l_c, held (l,), values (l,), S (l_c, l))`` (``l_c = -1``: the QP failed)."""
    l = task.u_star.size
    red = ReductionK(np.zeros(l, dtype=np.bool_), np.zeros(l), np.zeros((l, l)))
    l_c = reduce_step(call, task, red)
    return l_c, red.held, red.values, red.S[: max(l_c, 0)].copy()


@njit(cache=True)
def _count_free(held):
    c = 0
    for j in range(held.size):
        if not held[j]:
            c += 1
    return c


@njit(cache=True)
def _violating(u, held, lower, upper, j):
    return not held[j] and (u[j] > upper[j] + BOUND_TOL or u[j] < lower[j] - BOUND_TOL)


@njit(cache=True)
def _clamped(task, u, held, values):
    """:meth:`ServoTask.clamped`: hold besides ``held0`` every free input of ``u`` violating its bounds."""
    lower, upper, held0 = task.lower, task.upper, task.held
    for j in range(u.size):
        held[j] = held0[j] or _violating(u, held0, lower, upper, j)
        values[j] = task.held_values[j] if held0[j] else min(max(u[j], lower[j]), upper[j])


@njit(cache=True)
def _keep_rows(rows, l_c, S):
    """``S = I[rows[:l_c]]``."""
    l = S.shape[1]
    for i in range(l_c):
        for j in range(l):
            S[i, j] = 0.0
        S[i, rows[i]] = 1.0
    return l_c


@njit(cache=True)
def _wls_S(B, weights, held, S):
    """``S = B_F^T W`` for the free inputs F (:func:`reduction.wls.wls_reduction`)."""
    l = held.size
    i = 0
    for f in range(l):
        if held[f]:
            continue
        for j in range(l):
            S[i, j] = B[j, f] * weights[j]
        i += 1
    return i


@njit(cache=True)
def _best_rows(task, held, values, l_c):
    """``row-drop`` ``mode = "best"``: the l_c rows whose linearized step leaves the least weighted error."""
    B, u_star, weights = task.B, task.u_star, task.weights
    l = held.size
    best, best_cost = task.priority[:l_c].copy(), np.inf
    rows, kept = np.arange(l_c), np.zeros(l, dtype=np.bool_)
    B_RF, du, r = np.empty((l_c, l_c)), np.empty(l), np.empty(l)
    piv = np.empty(l_c, dtype=np.int64)
    while True:
        for j in range(l):
            du[j] = values[j] - u_star[j] if held[j] else 0.0
        ok = True
        if l_c:
            for a in range(l_c):  # B_RF du_F = -B_RH du_H
                c, s = 0, 0.0
                for j in range(l):
                    if held[j]:
                        s += B[rows[a], j] * du[j]
                    else:
                        B_RF[a, c] = B[rows[a], j]
                        c += 1
                r[a] = -s
            sv = singular_values(B_RF)
            ok = sv.min() > 0 and sv.max() / sv.min() <= MAX_COND_ROWS  # np.linalg.cond, inf for a singular matrix
            if ok and lu_factor(B_RF, l_c, piv):
                lu_apply(B_RF, l_c, piv, r)
                scatter_free(held, r, du)
        if ok:
            kept[:] = False
            for a in range(l_c):
                kept[rows[a]] = True
            cost = 0.0
            for d in range(l):
                if not kept[d]:
                    e = 0.0
                    for j in range(l):
                        e += B[d, j] * du[j]
                    cost += weights[d] * e * e
            if cost < best_cost - COST_TIE:
                best, best_cost = rows.copy(), cost
        if not _next_combination(rows, l):
            break
    return best


@njit(cache=True)
def _next_combination(rows, l):
    """Advance ``rows`` to the next l-choose-k combination in :func:`itertools.combinations` order."""
    k = rows.size
    i = k - 1
    while i >= 0 and rows[i] == l - k + i:
        i -= 1
    if i < 0:
        return False
    rows[i] += 1
    for j in range(i + 1, k):
        rows[j] = rows[j - 1] + 1
    return True


@njit(cache=True)
def _predicted(task, held, values):
    """:meth:`ServoTask.predicted`: least-squares torque (l,) of the linearized task with ``held`` fixed."""
    B, u_star, weights = task.B, task.u_star, task.weights
    l = held.size
    u, f = np.empty(l), 0
    for j in range(l):
        u[j] = values[j] if held[j] else u_star[j]
        f += not held[j]
    if 0 < f < l:
        A, rhs = np.empty((l, f)), np.empty(l)
        for i in range(l):
            w, s, c = np.sqrt(weights[i]), 0.0, 0
            for j in range(l):
                if held[j]:
                    s += w * B[i, j] * (values[j] - u_star[j])
                else:
                    A[i, c] = w * B[i, j]
                    c += 1
            rhs[i] = -s
        x = min_norm_lstsq(A, rhs, EPS * l)
        c = 0
        for j in range(l):
            if not held[j]:
                u[j] += x[c]
                c += 1
    return u


@njit(cache=True)
def _redistributed(task, held, values):
    """``wls`` ``form = "redistributed"``: clamp, re-solve the least squares for the others, repeat."""
    lower, upper = task.lower, task.upper
    _clamped(task, task.u_trial, held, values)
    for _ in range(held.size):
        u = _predicted(task, held, values)
        new = False
        for j in range(held.size):
            if _violating(u, held, lower, upper, j):
                values[j] = min(max(u[j], lower[j]), upper[j])
                held[j] = new = True
        if not new:
            break


@njit(cache=True)
def _active_set(task, held, values):
    """``wls`` ``form = "active-set"`` (Haerkegaard): see :meth:`reduction.wls.WeightedLeastSquares._active_set`."""
    u_trial, lo, up, held0 = task.u_trial, task.lower, task.upper, task.held
    l = held.size
    u = np.empty(l)
    for j in range(l):
        u[j] = task.held_values[j] if held0[j] else min(max(u_trial[j], lo[j]), up[j])
        held[j] = held0[j] or u[j] != u_trial[j]
    BWB = gram(task.B, task.weights)
    for _ in range(MAX_ACTIVE_SET_ITER):
        p = _predicted(task, held, u)
        for j in range(l):
            p[j] -= u[j]
        alpha, block = 1.0, -1
        for j in range(l):
            if not held[j] and abs(p[j]) > 0:
                a = ((up[j] if p[j] > 0 else lo[j]) - u[j]) / p[j]
                if a < alpha:
                    alpha, block = a, j
        for j in range(l):
            u[j] += alpha * p[j]
        if block >= 0:
            u[block] = up[block] if p[block] > 0 else lo[block]
            held[block] = True
            continue
        g = matvec(BWB, u, task.u_star)
        j_min, lam_min = -1, np.inf
        for j in range(l):
            if held[j] and not held0[j]:
                lam = -(1.0 if u[j] >= up[j] else -1.0) * g[j]
                if lam < lam_min:
                    j_min, lam_min = j, lam
        if j_min < 0 or lam_min >= -KKT_TOL * (1 + absmax(g)):
            break
        held[j_min] = False
    values[:] = u


@njit(cache=True)
def _qp(task, rho, held, values):
    """``qp``: solve the box QP exactly, hold the inputs at a bound, ``S = B_F^T W`` (:class:`reduction.qp.BoxQP`)."""
    lower, upper = task.lower, task.upper
    l = held.size
    P = gram(task.B, task.weights)  # 2 (B^T W B + rho I), q = -2 (B^T W B u* + rho u_prev)
    q = matvec(P, task.u_star, np.zeros(l))
    fixed, fixed_values = task.held.copy(), task.held_values.copy()
    if task.round:
        _clamped(task, task.u_trial, fixed, fixed_values)
    lb, ub = np.empty(l), np.empty(l)
    for i in range(l):
        q[i] = -2 * (q[i] + rho * task.u_prev[i])
        for j in range(l):
            P[i, j] = 2 * (P[i, j] + (rho if i == j else 0.0))
        lb[i] = fixed_values[i] if fixed[i] else lower[i]
        ub[i] = fixed_values[i] if fixed[i] else upper[i]
    x = box_qp(P, q, lb, ub)
    if x.size == 0:
        return False
    for j in range(l):
        u = min(max(x[j], lower[j]), upper[j])
        at_upper, at_lower = u >= upper[j] - ACTIVE_TOL, u <= lower[j] + ACTIVE_TOL
        held[j] = fixed[j] or at_upper or at_lower
        values[j] = fixed_values[j] if fixed[j] else (upper[j] if at_upper else lower[j])
    return True
