"""``mpc`` compiled (numba): the block model, the gate, the condensed box QP and the plan, per step.

The kernel of :meth:`reduction.mpc.MPC.reduce` (the reference) for the modes
its :meth:`~reduction.mpc.MPC.kernel` declares: the weighted QP (``mode =
"weighted"``, and ``"priority"`` as the weight ratio), ``output = "hold" |
"reduce"``, the gate with ``gate_margin`` and ``gate_release``, box-only
horizons (no known rate limit).  Per step, with ``K`` blocks of ``m`` steps
(the symbols of :mod:`reduction.mpc_model`):

* block model: ``A_0 = B / kappa`` and ``u_ref,0`` from the step, ``A_k`` and
  ``u_ref,k`` (k >= 1) read from the model along the preview built once per
  run (:data:`~reduction.loop.compiled.records.MPCK` ``A_mean``, ``u_mean``),
  ``d0 = edd* - A_0 (u* - u_ref,0)``;
* the gate: the unconstrained CTC's torques ``u_k = u_ref,k + A_k^{-1}
  (edd(k Delta) - d0)`` inside the box keep ``u*`` (the identity reduction);
* else the condensed QP ``P = 2 (M o (Y^T W Y)) + 2 r I``, ``q``
  (:func:`reduction.mpc_model.acceleration_qp`), solved by the warm-started
  active set (:mod:`.mpc_qp`) from the plan of the previous step shifted,
  a cold start, then the backend (``active-set``: :func:`.lsq.box_qp`
  compiled; a library: :func:`library_solve`, called from the kernel);
* the output: every input held at ``u_0``, or for ``"reduce"`` the inputs at a
  bound held and ``S = B_F^T W (I - rr^T)`` for the others.
"""

from __future__ import annotations

import numpy as np
from numba import njit, objmode

from dynamics.compiled import lu_apply, lu_factor
from dynamics.tolerances import ACTIVE_TOL, BOUND_TOL

from .lsq import box_qp, singular_values
from .mpc_qp import box_qp_active_set

#: Warm-started iterations before the cold start (:func:`reduction.mpc_model.box_qp_active_set`'s default).
WARM_ITER = 60
#: Largest ``cond(S B_F)`` for ``output = "reduce"`` (:data:`reduction.mpc.MAX_COND`).
MAX_COND = 1e8

_backends = {}


def library_solve(code, P, q, lb, ub):
    """The box QP by the library backend ``MPC_BACKENDS[code]``: ``(x (k,), inexact)``; x empty on failure.

    As :meth:`reduction.mpc_solve.PlanSolver.backend_solution`: an answer that
    fails the backend's optimality check but is finite is used (``inexact`` 1).
    """
    from ...kernel_call import MPC_BACKENDS
    from ...qp import QPError, make_backend

    name = MPC_BACKENDS[code]
    if name not in _backends:
        _backends[name] = make_backend(name)
    try:
        return np.clip(_backends[name](P, q, lb, ub).x, lb, ub), 0
    except QPError as exc:
        x = getattr(exc.solution, "x", None)
        if x is None or not np.all(np.isfinite(x)):
            return np.empty(0), 0
        return np.clip(x, lb, ub), 1
    except Exception:  # a backend may raise on failure: the kernel reports a failed strategy
        return np.empty(0), 0


@njit(cache=True)
def _library(code, P, q, lb, ub):
    with objmode(x="float64[:]", inexact="int64"):
        x, inexact = library_solve(code, P, q, lb, ub)
    return x, inexact


@njit(cache=True)
def block_model(task, mp, k, e0, edot0, kappa, P_gain, D_gain, h):
    """``(A (K, l, l), u_ref (K, l), d0 (l,))`` of step k (:meth:`reduction.mpc.MPC.block_model`)."""
    K, l, n_p = mp.K, task.u_star.size, mp.u_mean.shape[0]
    A, u_ref, d0 = np.empty((K, l, l)), np.empty((K, l)), np.empty(l)
    for a in range(l):
        for c in range(l):
            A[0, a, c] = task.B[a, c] / kappa
        u_ref[0, a] = mp.u_ref[min(k, mp.u_ref.shape[0] - 1), a]
    for b in range(1, K):
        i = min(k + mp.m * b, n_p - 1)
        A[b] = mp.A_mean[i]
        u_ref[b] = mp.u_mean[i]
    for a in range(l):
        s = 0.0
        for c in range(l):
            s += A[0, a, c] * (task.u_star[c] - u_ref[0, c])
        d0[a] = -(D_gain * edot0[a] + P_gain * (e0[a] + h * edot0[a])) / kappa - s
    return A, u_ref, d0


@njit(cache=True)
def unconstrained_torques(A, u_ref, d0, u_star, e0, edot0, Phi, P_gain, D_gain):
    """The gate's plan (K, l): :func:`reduction.mpc_model.unconstrained_torques`; NaN for a singular ``A_k``."""
    K, l = u_ref.shape
    U, work, piv, rhs = np.empty((K, l)), np.empty((l, l)), np.empty(l, dtype=np.int64), np.empty(l)
    U[0] = u_star
    for b in range(1, K):
        F = Phi[b]
        for a in range(l):
            e = F[0, 0] * e0[a] + F[0, 1] * edot0[a]
            ed = F[1, 0] * e0[a] + F[1, 1] * edot0[a]
            rhs[a] = -(P_gain * e + D_gain * ed) - d0[a]
        work[:] = A[b]
        if not lu_factor(work, l, piv):
            U[:] = np.nan
            return U
        lu_apply(work, l, piv, rhs)
        for a in range(l):
            U[b, a] = u_ref[b, a] + rhs[a]
    return U


@njit(cache=True)
def gate_keeps(U, lower, upper, margin):
    """:func:`reduction.mpc_rate.gate_keeps` on the box-only horizon (every block has the step's box)."""
    K, l = U.shape
    tol0, tol = BOUND_TOL + min(margin, 0.0), BOUND_TOL + margin
    for b in range(K):
        t = tol0 if b == 0 else tol
        for a in range(l):
            if not np.isfinite(U[b, a]) or U[b, a] > upper[a] + t or U[b, a] < lower[a] - t:
                return False
    return True


@njit(cache=True)
def condensed_qp(A, u_ref, d0, e0, edot0, w, mp, P):
    """The weighted box QP into ``P`` (K l, K l); returns ``q`` (K l,) (:func:`reduction.mpc_model.box_qp`)."""
    K, l = u_ref.shape
    M, Zx, r = mp.M, mp.Zx, mp.r
    for b in range(K):
        for c in range(l):
            for i in range(b, K):  # the upper blocks, mirrored: P is symmetric
                for d in range(l):
                    s = 0.0
                    for j in range(l):
                        s += A[b, j, c] * (w[j] * A[i, j, d])
                    P[b * l + c, i * l + d] = P[i * l + d, b * l + c] = 2.0 * (M[b, i] * s)
    for i in range(K * l):
        P[i, i] += 2.0 * r
    cw = np.empty((K, l))  # w = Y U + c: the block accelerations' constant part
    for b in range(K):
        for a in range(l):
            s = 0.0
            for c in range(l):
                s += A[b, a, c] * u_ref[b, c]
            cw[b, a] = d0[a] - s
    gw = np.empty((K, l))  # g = (M c + Zx x0) W, per block and row
    for b in range(K):
        for a in range(l):
            s = 0.0
            for i in range(K):
                s += M[b, i] * cw[i, a]
            gw[b, a] = (s + (Zx[b, 0] * e0[a] + Zx[b, 1] * edot0[a])) * w[a]
    q = np.empty(K * l)
    for b in range(K):
        for c in range(l):
            s = 0.0
            for a in range(l):
                s += A[b, a, c] * gw[b, a]
            q[b * l + c] = 2.0 * s - 2.0 * r * u_ref[b, c]
    return q


@njit(cache=True)
def shifted_plan(mp, k, h, start):
    """The warm start (K l,): the last plan moved on by the steps since, else ``start`` (:meth:`MPC._shifted`)."""
    if mp.plan_step[0] < 0:
        return start
    K, l = mp.K, start.size // mp.K
    out = np.empty(K * l)
    for b in range(K):
        pos = b + (k - mp.plan_step[0]) * h / mp.delta
        i = min(int(pos), K - 1)
        j = min(i + 1, K - 1)
        f = min(max(pos - i, 0.0), 1.0)
        for a in range(l):
            out[b * l + a] = (1 - f) * mp.plan[i * l + a] + f * mp.plan[j * l + a]
    return out


@njit(cache=True)
def solve_plan(P, q, lb, ub, warm, mp, counts):
    """:meth:`reduction.mpc_solve.PlanSolver.solve` on the box QP: ``U`` (K l,), empty if every way failed.

    ``counts`` (6,) receives this solve's :data:`~reduction.loop.compiled.records.MPC_INFO` counts.
    """
    k = q.size
    x, L = np.empty(k), mp.Lw
    counts[1] += 1
    if mp.warm_start:
        if box_qp_active_set(P, q, lb, ub, warm, WARM_ITER, x, L):
            return x
        if box_qp_active_set(P, q, lb, ub, np.zeros(k), 4 * k, x, L):
            counts[3] += 1
            return x
    counts[2] += 1
    if mp.backend == 0:
        return box_qp(P, q, lb, ub)
    x, inexact = _library(mp.backend, P, q, lb, ub)
    counts[4] += inexact
    return x


@njit(cache=True)
def hold_plan(u0, red):
    """Every input held at ``u0``: ``l_c = 0``."""
    red.held[:] = True
    red.values[:] = u0
    return 0


@njit(cache=True)
def reduce_output(task, u0, red):
    """``output = "reduce"`` (:meth:`reduction.mpc.MPC._output`): ``(l_c, cond(S B_F))``, or ``(0, -1)`` held."""
    l = u0.size
    held, values, S = red.held, red.values, red.S
    n_held = 0
    for j in range(l):
        up, low = u0[j] >= task.upper[j] - ACTIVE_TOL, u0[j] <= task.lower[j] + ACTIVE_TOL
        held[j] = up or low
        values[j] = task.upper[j] if up else (task.lower[j] if low else u0[j])
        n_held += held[j]
    if n_held == 0 or n_held == l:
        return hold_plan(u0, red), -1.0
    rr, norm2 = np.empty(l), 0.0
    for a in range(l):  # the planned residual B (u_0 - u*)
        s = 0.0
        for c in range(l):
            s += task.B[a, c] * (u0[c] - task.u_star[c])
        rr[a] = s
        norm2 += s * s
    l_c = 0
    for f in range(l):  # S = B_F^T W (I - r r^T / |r|^2)
        if held[f]:
            continue
        for j in range(l):
            s = 0.0
            for a in range(l):
                proj = (1.0 if a == j else 0.0) - (rr[a] * rr[j] / norm2 if norm2 > 0 else 0.0)
                s += task.B[a, f] * task.weights[a] * proj
            S[l_c, j] = s
        l_c += 1
    SB = np.empty((l_c, l_c))
    for i in range(l_c):
        c = 0
        for f in range(l):
            if not held[f]:
                s = 0.0
                for a in range(l):
                    s += S[i, a] * task.B[a, f]
                SB[i, c] = s
                c += 1
    sv = singular_values(SB)
    cond = sv.max() / sv.min() if sv.min() > 0 else np.inf
    if not cond <= MAX_COND:
        return hold_plan(u0, red), -1.0
    return l_c, cond


@njit(cache=True)
def mpc_step(task, red, mp, k, e0, edot0, h, P_gain, D_gain):
    """One call of ``mpc`` at step k: the reduction into ``red``; ``l_c`` or -1 (the QP found no solution).

    ``e0``, ``edot0`` (l,): the measured servo error (m) and rate (m/s).
    Updates the plan and the counts of ``mp``.
    """
    l = task.u_star.size
    if task.round > 0:  # the nonlinear step pushed a free torque out: hold all
        for j in range(l):
            clipped = min(max(task.u_trial[j], task.lower[j]), task.upper[j])
            red.values[j] = task.held_values[j] if task.held[j] else clipped
        red.held[:] = True
        return 0
    kappa = 1.0 + h * D_gain + h * h * P_gain
    A, u_ref, d0 = block_model(task, mp, k, e0, edot0, kappa, P_gain, D_gain, h)
    U_unc = unconstrained_torques(A, u_ref, d0, task.u_star, e0, edot0, mp.Phi, P_gain, D_gain)
    planned = mp.plan_step[0] >= 0 and k - mp.plan_step[0] == 1
    if gate_keeps(U_unc, task.lower, task.upper, -mp.gate_release if planned else mp.gate_margin):
        mp.plan_step[0] = -1
        red.held[:] = False
        red.values[:] = 0.0
        for i in range(l):
            for j in range(l):
                red.S[i, j] = 1.0 if i == j else 0.0
        return l
    K = mp.K
    lb, ub, start = np.empty(K * l), np.empty(K * l), np.empty(K * l)
    for b in range(K):
        for a in range(l):
            lb[b * l + a], ub[b * l + a] = task.lower[a], task.upper[a]
            start[b * l + a] = min(max(U_unc[b, a], task.lower[a]), task.upper[a])
    warm = shifted_plan(mp, k, h, start)
    w = task.weights * mp.factor
    P = mp.Pw
    q = condensed_qp(A, u_ref, d0, e0, edot0, w, mp, P)
    counts = np.zeros(7)
    counts[0] = 1.0
    U = solve_plan(P, q, lb, ub, warm, mp, counts)
    if U.size == 0:
        return -1
    for i in range(K * l):
        mp.plan[i] = min(max(U[i], lb[i]), ub[i])
    mp.plan_step[0] = k
    l_c, counts[6] = hold_plan(mp.plan[:l].copy(), red), -1.0
    if mp.output_reduce:
        l_c, counts[6] = reduce_output(task, mp.plan[:l].copy(), red)
    _record(mp.info, counts)
    return l_c


@njit(cache=True)
def _record(info, counts):
    """Sum, maximum and number of records (rows of ``info`` (3, 7)) of a planning step's counts; -1: not recorded."""
    for i in range(counts.size):
        if counts[i] >= 0:
            info[0, i] += counts[i]
            info[1, i] = max(info[1, i], counts[i]) if info[2, i] else counts[i]
            info[2, i] += 1
