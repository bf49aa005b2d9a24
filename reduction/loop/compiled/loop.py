"""The closed loop compiled: one call per run, no Python per step (numba).

The loop of :func:`reduction.simulate` with :class:`reduction.Controller`'s
reduction rounds (the Python code stays the reference and the path for
everything else; :mod:`reduction.loop.engine` chooses).  Per step: measurement,
the Newton CTC step (:func:`dynamics.compiled.ctc.newton`), when a torque leaves
the box the task linearization and the strategy's rounds
(:mod:`reduction.loop.compiled.strategies`) with their reduced Newton solves, the
servo cost, actuator clipping and the plant step
(:func:`dynamics.compiled.inplace.plant_step`).

Outcome codes (``stage`` of :func:`run_loop`): 0 ok, :data:`FULL_FAILED`,
:data:`REDUCED_FAILED`, :data:`STRATEGY_FAILED`, :data:`PLANT_FAILED`
(non-finite state), :data:`SINGULAR_TASK`, :data:`SINGULAR_PLANT`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import CONVERGED, lu_apply, lu_factor, newton, plant_step, sensitivity

from ...base import BOUND_TOL
from .lsq import scatter_free
from .strategies import QP, reduce_step

FULL_FAILED, REDUCED_FAILED, STRATEGY_FAILED, PLANT_FAILED, SINGULAR_TASK, SINGULAR_PLANT = 1, 2, 3, 4, 5, 6


@njit(cache=True)
def _outside(u, lower, upper, held):
    for j in range(u.size):
        if not held[j] and (u[j] - upper[j] > BOUND_TOL or lower[j] - u[j] > BOUND_TOL):
            return True
    return False


@njit(cache=True)
def _same(held, values, S, l_c, p_held, p_values, p_S, p_lc):
    """:meth:`Reduction.same_as`."""
    if l_c != p_lc:
        return False
    for j in range(held.size):
        if held[j] != p_held[j] or (held[j] and values[j] != p_values[j]):
            return False
    for i in range(l_c):
        for j in range(held.size):
            if S[i, j] != p_S[i, j]:
                return False
    return True


@njit(cache=True)
def _identity(held, S, l_c):
    """:attr:`Reduction.is_identity`."""
    l = held.size
    if l_c != l or held.any():
        return False
    for i in range(l):
        for j in range(l):
            if S[i, j] != (1.0 if i == j else 0.0):
                return False
    return True


@njit(cache=True)
def _predict(full, X, B, held, values, S, l_c, start):
    """:meth:`dynamics.ctc.CTCStep.predicted_start`: the reduced solve's start from the linear prediction.

    ``full = (y, lam, u)`` of the full step, ``start = (y, lam, u)`` written.
    """
    fy, flam, fu = full
    ry, rlam, ru = start
    n, m, l = fy.size, flam.size, fu.size
    du = np.zeros(l)
    for j in range(l):
        if held[j]:
            du[j] = values[j] - fu[j]
    if l_c:
        A, rhs, piv = np.empty((l_c, l_c)), np.zeros(l_c), np.empty(l_c, dtype=np.int64)
        for i in range(l_c):  # S B_F du_F = -S B_H du_H
            c = 0
            for j in range(l):
                sb = 0.0
                for r in range(l):
                    sb += S[i, r] * B[r, j]
                if held[j]:
                    rhs[i] -= sb * du[j]
                else:
                    A[i, c] = sb
                    c += 1
        if not lu_factor(A, l_c, piv):
            ry[:], rlam[:], ru[:] = fy, flam, fu
            return
        lu_apply(A, l_c, piv, rhs)
        scatter_free(held, rhs, du)
    for i in range(n + m):
        s = 0.0
        for j in range(l):
            s += X[i, j] * du[j]
        if i < n:
            ry[i] = fy[i] - s
        else:
            rlam[i - n] = flam[i - n] - s
    for j in range(l):
        ru[j] = values[j] if held[j] else fu[j] + du[j]


@njit(cache=True)
def _servo_cost(R, nm, weights):
    s = 0.0
    for j in range(weights.size):
        s += weights[j] * R[nm + j] * R[nm + j]
    return s


@njit(cache=True)
def _measure(q, y, qm, ym, q_last, k, h, noise, quantization, exact):
    """:meth:`dynamics.plant.Measurement.read` with the step's noise row ``noise[k]`` drawn beforehand."""
    for i in range(q.size):
        v = q[i]
        if noise.shape[0]:
            v = v + noise[k, i]
        if quantization:
            v = np.round(v / quantization) * quantization
        qm[i] = v
        ym[i] = y[i] if (exact or k == 0) else (v - q_last[i]) / h
        q_last[i] = v


@njit(cache=True)
def _rounds(k, qm, ym, model, servo, gains, bounds, strategy, out, w, counts):
    """The seed's rounds at step ``k`` (:meth:`reduction.Controller._reduce`): ask, solve reduced, repeat.

    Returns ``(stage, newton, reduced)``: a failure's stage (0 if none) and
    Newton outcome, and whether a reduced solve's torque (in ``w``'s ``ru``)
    is the step's.
    """
    h, P, D, tol, max_iter, _, _ = gains
    lower, upper, weights, priority = bounds
    code, order, rho = strategy
    _, _, _, held_out, iters, rounds_out, cost = out
    nw, _, _, _, _, _, fy, flam, fu, ry, rlam, ru, B, X, u_prev, _, red, prev = w
    hr, vr, Sr = red
    p_held, p_values, p_S = prev
    l, nm = fu.size, fy.size + flam.size
    if not sensitivity(qm, ym, fy, flam, fu, h, P, D, model, servo, nw, B, X):
        return SINGULAR_TASK, (0, 0, 0.0), False
    has_prev, p_lc, reduced, trial, n_rounds = False, -1, False, fu, 0
    for n_rounds in range(1, l + 1):
        task = (B, fu, trial, lower, upper, weights, priority, u_prev, held_out[k], trial, n_rounds - 1)
        counts[0] += 1
        l_c = reduce_step(code, order, rho, task, hr, vr, Sr)
        if l_c < 0:
            rounds_out[k], cost[k] = n_rounds, 0.0
            return STRATEGY_FAILED, (0, iters[k], 0.0), False
        counts[1] += int(code == QP)
        if (has_prev and _same(hr, vr, Sr, l_c, p_held, p_values, p_S, p_lc)) or (
            not has_prev and _identity(hr, Sr, l_c)
        ):
            break
        _predict((fy, flam, fu), X, B, hr, vr, Sr, l_c, (ry, rlam, ru))
        free = ~hr
        status, it, res = newton(qm, ym, ry, rlam, ru, free, Sr, l_c, True, h, P, D, model, servo, tol, max_iter, nw)
        iters[k] += it
        held_out[k, :] = hr
        if status != CONVERGED:
            rounds_out[k], cost[k] = n_rounds, 0.0
            return REDUCED_FAILED, (status, it, res), False
        p_held[:] = hr
        p_values[:] = vr
        p_S[:l_c] = Sr[:l_c]
        has_prev, p_lc, reduced, trial = True, l_c, True, ru
        cost[k] = _servo_cost(nw[0], nm, weights)
        if not _outside(ru, lower, upper, hr):
            break
    rounds_out[k] = n_rounds
    return 0, (0, 0, 0.0), reduced


@njit(cache=True)
def run_loop(model, plant_model, servo_tab, gains, bounds, strategy, meas, out, w):
    """Run the closed loop; the trajectories are written into ``out``.

    Parameters
    ----------
    model, plant_model : tuple
        The controller's and the plant's model data (:func:`dynamics.compiled.inplace.model_data`).
    servo_tab : tuple ``(G (l, n), r, c_s, bias (K, l))``
        Servo terms of every step, row k at ``t_{k+1}``.
    gains : tuple ``(h, P, D, tol, max_iter, substeps, projection_iter)``
    bounds : tuple ``(lower, upper, weights (l,), priority (l,) int)``
    strategy : tuple ``(code, order (l,) int, rho)``; code 0: no strategy.
    meas : tuple ``(noise (K, n) or (0, n), quantization, exact)``
    out : tuple ``(q, y (K+1, n), u_cmd, held (K+1, l), iters, rounds (K+1,) int, cost (K+1,))``
        ``q[0]``, ``y[0]`` hold the (projected) initial state.
    w : tuple
        Work arrays (:func:`reduction.loop.engine.loop_work`).

    Returns
    -------
    stage : int
        0 or the failure's code (module docstring).
    k_end : int
        Index of the last sample.
    newton : ``(code, iterations, residual)`` of a failed Newton solve
    counts : ``(strategy_calls, qp_solves)``
    """
    G, R_tab, C_tab, BIAS_tab = servo_tab
    h, P, D, tol, max_iter, substeps, proj_iter = gains
    lower, upper = bounds[0], bounds[1]
    code = strategy[0]
    noise, quantization, exact = meas
    q, y, u_cmd, held_out, iters, _, _ = out
    nw, rk, pw, qm, ym, q_last, fy, flam, fu, _, _, ru, _, _, u_prev, u_clip, red, _ = w
    S = red[2]  # unused by the full step
    l, K = lower.size, R_tab.shape[0]
    free_all = np.ones(l, dtype=np.bool_)
    counts = np.zeros(2, dtype=np.int64)  # strategy calls, QP solves
    guess = False
    for k in range(K):
        servo = (G, R_tab[k], C_tab[k], BIAS_tab[k])
        _measure(q[k], y[k], qm, ym, q_last, k, h, noise, quantization, exact)
        if not guess:
            fy[:] = ym
            flam[:] = 0.0
            fu[:] = 0.0
        status, it, res = newton(qm, ym, fy, flam, fu, free_all, S, l, False, h, P, D, model, servo, tol, max_iter, nw)
        held_out[k, :] = False
        iters[k] = it
        if status != CONVERGED:
            return FULL_FAILED, k, (status, it, res), (counts[0], counts[1])
        guess = True
        u_out = fu
        if code and _outside(fu, lower, upper, held_out[k]):
            stage, newton_out, reduced = _rounds(k, qm, ym, model, servo, gains, bounds, strategy, out, w, counts)
            if stage:
                return stage, k, newton_out, (counts[0], counts[1])
            if reduced:
                u_out = ru
        u_cmd[k] = u_out
        for j in range(l):
            u_clip[j] = min(max(u_out[j], lower[j]), upper[j])
        u_prev[:] = u_clip
        q[k + 1] = q[k]
        y[k + 1] = y[k]
        if not plant_step(q[k + 1], y[k + 1], u_clip, h, substeps, plant_model, proj_iter, rk, pw):
            return SINGULAR_PLANT, k, (0, 0, 0.0), (counts[0], counts[1])
        if not (np.all(np.isfinite(q[k + 1])) and np.all(np.isfinite(y[k + 1]))):
            return PLANT_FAILED, k, (0, 0, 0.0), (counts[0], counts[1])
    return 0, K, (0, 0, 0.0), (counts[0], counts[1])
