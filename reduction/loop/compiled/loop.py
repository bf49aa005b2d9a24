"""The closed loop compiled: one call per run, no Python per step (numba).

The loop of :func:`reduction.simulate` with :class:`reduction.Controller`'s
reduction rounds (the Python code stays the reference and the path for
everything else; :mod:`reduction.loop.engine` chooses).  Per step: measurement
(encoders or coordinates, and an estimator: :mod:`dynamics.compiled.sensing`),
the Newton CTC step (:func:`dynamics.compiled.ctc.newton`), when a torque leaves
the box the task linearization and the strategy's rounds
(:mod:`reduction.loop.compiled.strategies`) with their reduced Newton solves, the
servo cost, the actuator (:mod:`reduction.loop.compiled.actuator`: the step's
box before the controller, delay, rate limit and lag after it) and the plant step
(:func:`dynamics.compiled.inplace.plant_step`).

Outcome codes (``stage`` of :func:`run_loop`): 0 ok, :data:`FULL_FAILED`,
:data:`REDUCED_FAILED`, :data:`STRATEGY_FAILED`, :data:`PLANT_FAILED`
(non-finite state), :data:`SINGULAR_TASK`, :data:`SINGULAR_PLANT`, :data:`MEASUREMENT_FAILED`
(an encoder reading no configuration has, :func:`dynamics.compiled.sensing.read`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import CONVERGED, lu_apply, lu_factor, newton, plant_step, sensing, sensitivity
from dynamics.tolerances import BOUND_TOL

from ...kernel_call import IGNORE, MPC, QP
from .actuator import apply, step_box
from .lsq import scatter_free
from .mpc import mpc_step
from .records import BoundsK, TaskK
from .strategies import reduce_step

FULL_FAILED, REDUCED_FAILED, STRATEGY_FAILED, PLANT_FAILED, SINGULAR_TASK, SINGULAR_PLANT = 1, 2, 3, 4, 5, 6
#: The measurement failed: the newton tuple's code is :func:`dynamics.compiled.sensing.read`'s.
MEASUREMENT_FAILED = 7


@njit(cache=True)
def _outside(u, lower, upper, held):
    for j in range(u.size):
        if not held[j] and (u[j] - upper[j] > BOUND_TOL or lower[j] - u[j] > BOUND_TOL):
            return True
    return False


@njit(cache=True)
def _same(red, l_c, prev, p_lc):
    """:meth:`Reduction.same_as` of two :data:`~reduction.loop.compiled.records.ReductionK` (``l_c`` rows each)."""
    if l_c != p_lc:
        return False
    for j in range(red.held.size):
        if red.held[j] != prev.held[j] or (red.held[j] and red.values[j] != prev.values[j]):
            return False
    for i in range(l_c):
        for j in range(red.held.size):
            if red.S[i, j] != prev.S[i, j]:
                return False
    return True


@njit(cache=True)
def _identity(red, l_c):
    """:attr:`Reduction.is_identity`."""
    l = red.held.size
    if l_c != l or red.held.any():
        return False
    for i in range(l):
        for j in range(l):
            if red.S[i, j] != (1.0 if i == j else 0.0):
                return False
    return True


@njit(cache=True)
def _predict(w, red, l_c):
    """:meth:`dynamics.ctc.CTCStep.predicted_start`: the reduced solve's start from the linear prediction.

    From the full step ``(w.fy, w.flam, w.fu)`` and its sensitivity ``w.X``,
    ``w.B``; the start written into ``(w.ry, w.rlam, w.ru)``.
    """
    fy, flam, fu, ry, rlam, ru = w.fy, w.flam, w.fu, w.ry, w.rlam, w.ru
    X, B, held, values, S = w.X, w.B, red.held, red.values, red.S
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
def _ask(call, task, red, mp, k, w, servo, gains):
    """The strategy's reduction of ``task`` (:func:`.strategies.reduce_step`, or :func:`.mpc.mpc_step` for ``MPC``)."""
    if call.code != MPC:
        return reduce_step(call, task, red)
    G, l = servo[0], task.u_star.size
    e0, edot0 = np.empty(l), np.empty(l)
    for a in range(l):  # phi_s = G q - r and its rate G y + c at the measured state, t_k
        s = v = 0.0
        for i in range(G.shape[1]):
            s += G[a, i] * w.qm[i]
            v += G[a, i] * w.ym[i]
        e0[a], edot0[a] = s - mp.r0[k, a], v + mp.c0[k, a]
    return mpc_step(task, red, mp, k, e0, edot0, gains.h, gains.P, gains.D)


@njit(cache=True)
def _rounds(k, model, servo, gains, bounds, call, out, w, counts, mp):
    """The seed's rounds at step ``k`` (:meth:`reduction.Controller._reduce`): ask, solve reduced, repeat.

    Returns ``(stage, newton, reduced)``: a failure's stage (0 if none) and
    Newton outcome, and whether a reduced solve's torque (in ``w.ru``) is
    the step's.
    """
    g, b, red, prev = gains, bounds, w.reduction, w.previous
    qm, ym, fy, flam, fu, ry, rlam, ru = w.qm, w.ym, w.fy, w.flam, w.fu, w.ry, w.rlam, w.ru
    l, nm = fu.size, fy.size + flam.size
    if not sensitivity(qm, ym, fy, flam, fu, g.h, g.P, g.D, model, servo, w.newton, w.B, w.X):
        return SINGULAR_TASK, (0, 0, 0.0), False
    has_prev, p_lc, reduced, trial, n_rounds = False, -1, False, fu, 0
    for n_rounds in range(1, l + 1):
        held0 = out.held[k]
        task = TaskK(w.B, fu, trial, b.lower, b.upper, b.weights, b.priority, w.u_prev, held0, trial, n_rounds - 1)
        counts[0] += 1
        l_c = _ask(call, task, red, mp, k, w, servo, gains)
        if l_c < 0:
            out.rounds[k], out.cost[k] = n_rounds, 0.0
            return STRATEGY_FAILED, (0, out.iterations[k], 0.0), False
        counts[1] += int(call.code == QP)
        if (has_prev and _same(red, l_c, prev, p_lc)) or (not has_prev and _identity(red, l_c)):
            break
        _predict(w, red, l_c)
        free = ~red.held
        status, it, res = newton(
            qm, ym, ry, rlam, ru, free, red.S, l_c, True, g.h, g.P, g.D, model, servo, g.tol, g.max_iter, w.newton
        )
        out.iterations[k] += it
        out.held[k, :] = red.held
        if status != CONVERGED:
            out.rounds[k], out.cost[k] = n_rounds, 0.0
            return REDUCED_FAILED, (status, it, res), False
        prev.held[:] = red.held
        prev.values[:] = red.values
        prev.S[:l_c] = red.S[:l_c]
        has_prev, p_lc, reduced, trial = True, l_c, True, ru
        out.cost[k] = _servo_cost(w.newton[0], nm, b.weights)
        if not _outside(ru, b.lower, b.upper, red.held):
            break
    out.rounds[k] = n_rounds
    return 0, (0, 0, 0.0), reduced


@njit(cache=True)
def run_loop(model, plant_model, servo_tab, gains, bounds, call, meas, out, w, act, mp):
    """Run the closed loop; the trajectories are written into ``out``.

    Parameters
    ----------
    model, plant_model : tuple
        The controller's and the plant's model data (:func:`dynamics.compiled.inplace.model_data`).
    servo_tab : ServoK
        Servo terms of every step, row k at ``t_{k+1}``.
    gains : GainsK
    bounds : BoundsK
    call : CallK
        The strategy's kernel (:mod:`reduction.kernel_call`); code ``IGNORE``: no reduction.
    meas : MeasureK
        The measurement (:func:`dynamics.compiled.sensing_data`).
    out : OutputK
        ``out.q[0]``, ``out.y[0]`` hold the (projected) initial state.
    w : WorkK
        Work arrays (:func:`reduction.loop.compiled.records.loop_work`).
    act : ActuatorK
        The actuator (:func:`reduction.loop.compiled.records.actuator_record`);
        ``act.applied`` receives the torques held.
    mp : MPCK
        ``mpc``'s model, plan and counts (:func:`reduction.loop.mpc_pack.mpc_record`); a placeholder
        for the other kernels.  ``MPC`` is asked at every step, the others when a torque leaves the box.

    The records are :mod:`reduction.loop.compiled.records`'s.

    Returns
    -------
    stage : int
        0 or the failure's code (module docstring).
    k_end : int
        Index of the last sample.
    newton : ``(code, iterations, residual)`` of a failed Newton solve
    counts : ``(strategy_calls, qp_solves)``
    """
    g, q, y = gains, out.q, out.y
    fy, flam, fu = w.fy, w.flam, w.fu
    S = w.reduction.S  # unused by the full step
    l, K = bounds.lower.size, servo_tab.r.shape[0]
    free_all = np.ones(l, dtype=np.bool_)
    counts = np.zeros(2, dtype=np.int64)  # strategy calls, QP solves
    guess = False
    box = BoundsK(act.box_lower, act.box_upper, bounds.weights, bounds.priority)  # the step's (step_box)
    for k in range(K):
        servo = (servo_tab.G, servo_tab.r[k], servo_tab.c_s[k], servo_tab.bias[k])
        step_box(k, act, w.u_prev)
        code = sensing.read(q[k], y[k], k, g.h, meas.sensing, meas.model, meas.work, w.qm, w.ym)
        if code:
            return MEASUREMENT_FAILED, k, (code, 0, 0.0), (counts[0], counts[1])
        if not guess:
            fy[:] = w.ym
            flam[:] = 0.0
            fu[:] = 0.0
        status, it, res = newton(
            w.qm, w.ym, fy, flam, fu, free_all, S, l, False, g.h, g.P, g.D, model, servo, g.tol, g.max_iter, w.newton
        )
        out.held[k, :] = False
        out.iterations[k] = it
        if status != CONVERGED:
            return FULL_FAILED, k, (status, it, res), (counts[0], counts[1])
        guess = True
        u_out, y_out = fu, fy
        if call.code != IGNORE and (call.code == MPC or _outside(fu, box.lower, box.upper, out.held[k])):
            stage, newton_out, reduced = _rounds(k, model, servo, gains, box, call, out, w, counts, mp)
            if stage:
                return stage, k, newton_out, (counts[0], counts[1])
            if reduced:
                u_out, y_out = w.ru, w.ry
        sensing.command(w.ym, y_out, g.h, meas.work)  # the commanded acceleration, for the Kalman estimator
        out.u_cmd[k] = u_out
        for j in range(l):
            w.u_prev[j] = min(max(u_out[j], box.lower[j]), box.upper[j])
        apply(k, u_out, act)
        u_k = act.applied[k]  # the torque held over the step
        q[k + 1] = q[k]
        y[k + 1] = y[k]
        if not plant_step(q[k + 1], y[k + 1], u_k, g.h, g.substeps, plant_model, g.projection_iter, w.rk, w.plant):
            return SINGULAR_PLANT, k, (0, 0, 0.0), (counts[0], counts[1])
        if not (np.all(np.isfinite(q[k + 1])) and np.all(np.isfinite(y[k + 1]))):
            return PLANT_FAILED, k, (0, 0, 0.0), (counts[0], counts[1])
    return 0, K, (0, 0, 0.0), (counts[0], counts[1])
