"""The compiled closed loop packed and run: :func:`run_compiled` (the choice is :mod:`.choice`'s).

The compiled loop runs a strategy through the kernel its
:meth:`~reduction.base.ReductionStrategy.kernel` names (None: the Python loop,
which stays the reference; :func:`~reduction.loop.choice.choose` decides,
numba-free).  ``qp`` has a kernel for its default backend, ``"active-set"``,
the exact primal active-set method whose NumPy reference is
:mod:`reduction.qp.active_set_backend`; ``qp`` with another backend runs the
Python loop under ``engine = "auto"`` and is refused under ``"compiled"``.
The records the kernels exchange are :mod:`.compiled.records`'s.
"""

from __future__ import annotations

import time

import numpy as np

from dynamics import compiled, joints, tolerances
from dynamics.actuator import Actuator
from dynamics.compiled import forget_stale, model_data, newton_message, newton_work, sensing_data
from dynamics.joints import ReconstructionError, reconstruction_message
from dynamics.tolerances import MAX_ITER, PROJECTION_ITER, TOL

from .. import kernel_call
from .choice import ENGINES, choose, compiled_reason, kernel_of
from .compiled import actuator as _actuator
from .compiled import loop as _loop
from .compiled import lsq as _lsq_kernels
from .compiled import mpc as _mpc
from .compiled import mpc_qp as _mpc_qp
from .compiled import preview as _preview
from .compiled import records
from .compiled import strategies as sk
from .compiled.records import BoundsK, GainsK, MeasureK, OutputK, ServoK, pack_call, pack_task
from .mpc_pack import model_record, record_for, strategy_info
from .result import LoopOutput

__all__ = [
    "ENGINES", "KERNEL_MODULES", "choose", "compiled_reason", "kernel_reduce", "mpc_kernel_reduce", "run_compiled",
]  # fmt: skip

#: The modules of the compiled loop's kernels, which call into one another, and what they read
#: (their files are :data:`reduction.loop.choice.KERNEL_SOURCES` ``["compiled"]``).
KERNEL_MODULES = (
    tolerances, joints, compiled.lu, compiled.inplace, compiled.ctc, compiled.sensing, kernel_call, records,
    _lsq_kernels, sk, _mpc_qp, _mpc, _actuator, _loop, _preview,
)  # fmt: skip
forget_stale(KERNEL_MODULES)  # before any kernel's first call: a cached one built from older sources compiles anew


def kernel_reduce(strategy, task):
    """``strategy``'s kernel on one task: the :class:`~reduction.base.Reduction` the compiled loop would use.

    Parameters
    ----------
    strategy : ReductionStrategy or None
    task : ServoTask

    Returns
    -------
    Reduction or None
        None where the QP kernel found no solution.

    Raises
    ------
    ValueError
        If the strategy names no kernel.
    """
    from ..base import Reduction

    call = kernel_of(strategy, task.l)
    if call is None:
        raise ValueError(f"strategy {strategy!r} has no kernel")
    l_c, held, values, S = sk.reduce_task(pack_call(call, task.priority), pack_task(task))
    return None if l_c < 0 else Reduction(held, values, S)


def mpc_kernel_reduce(strategy, task, record=None):
    """``mpc``'s kernel (:func:`reduction.loop.compiled.mpc.mpc_step`) on one task with a preview.

    Parameters
    ----------
    strategy : MPC
        Whose :meth:`~reduction.mpc.MPC.kernel` names ``MPC``.
    task : ServoTask
        With ``preview``, ``e0``, ``edot0``, ``h``, ``P``, ``D`` and ``step``.
    record : MPCK or None
        The record the previous task of the same run left (its plan and
        counts); None: a new one (:func:`reduction.loop.mpc_pack.model_record`).

    Returns
    -------
    reduction : Reduction or None
        None where the QP found no solution.
    record : MPCK
    """
    from ..base import Reduction

    call = kernel_of(strategy, task.l)
    if call is None or call.code != kernel_call.MPC:
        raise ValueError(f"strategy {strategy!r} has no mpc kernel")
    if record is None:
        record = model_record(call, task.h, task.P, task.D, task.priority, task.preview)
    red = records.reduction_work(task.l)
    f = np.ascontiguousarray
    e0, edot0 = f(task.e0, dtype=float), f(task.edot0, dtype=float)
    l_c = _mpc.mpc_step(pack_task(task), red, record, int(task.step), e0, edot0, task.h, task.P, task.D)
    if l_c < 0:
        return None, record
    return Reduction(red.held.copy(), red.values.copy(), red.S[:l_c].copy()), record


def run_compiled(setup, strategy, start, preview=None):
    """The closed loop of :func:`reduction.simulate` by :func:`~reduction.loop.compiled.loop.run_loop`.

    The strategy must name a kernel (:func:`~reduction.loop.choice.choose` checked).

    Parameters
    ----------
    setup : RunSetup
    strategy : ReductionStrategy or None
    start : tuple ``(q0, y0)``
        The projected initial state (n,) each.
    preview : Preview or None
        The nominal linearization along the reference, for ``mpc``'s kernel.

    Returns
    -------
    LoopOutput
    """
    model, plant_model, meas = setup.model, setup.plant, setup.new_measurement()
    n, m, l, n_steps, h = model.n, model.m, model.l, setup.n_steps, setup.h
    T = n_steps + 1
    t = np.arange(T) * h
    r, rd, rdd = setup.servo.reference(t[1:])
    servo_tab = ServoK(np.ascontiguousarray(setup.servo.G, dtype=float), r, -rd, -rdd)
    sensing, sensing_work, sensing_model = sensing_data(meas, model, h, start, n_steps)  # draws the noise
    out = _outputs(T, n, l, start)
    priority = np.asarray(setup.priority, dtype=np.int64)
    kernel = kernel_of(strategy, l)
    call = pack_call(kernel, priority)
    mp = record_for(kernel, setup, preview)
    gains = GainsK(h, setup.P, setup.D, TOL, MAX_ITER, int(setup.plant_substeps), PROJECTION_ITER)
    bounds = BoundsK(np.array(setup.lower), np.array(setup.upper), np.array(setup.weights), priority)
    w = records.loop_work(newton_work(n, m, l), n, m, l, plant_model.m)
    actuator = (setup.actuator or Actuator()).start(setup.lower, setup.upper, h)
    act = records.actuator_record(actuator, setup.known_rates is not None, T)
    clock = time.perf_counter()
    stage, k_end, newton_out, (calls, qp) = _loop.run_loop(
        model_data(model, setup.controller_friction),
        model_data(plant_model, setup.friction),
        servo_tab,
        gains,
        bounds,
        call,
        MeasureK(sensing, sensing_work, sensing_model),
        out,
        w,
        act,
        mp,
    )
    wall = time.perf_counter() - clock
    if stage == _loop.MEASUREMENT_FAILED:
        status, message = _measurement_failed(newton_out[0], t[k_end], sensing_work)
    else:
        status, message = _outcome(stage, newton_out, t[min(k_end + 1, n_steps)], strategy)
    qp += int(mp.info[0, 1])  # mpc's QP solves
    info = strategy_info(mp) if kernel.code == kernel_call.MPC else {}
    if kernel.code == kernel_call.QP and qp:
        info = {"qp_solves": {"sum": float(qp), "max": 1.0}}
    keep = slice(0, k_end + 1)
    q, y, u_cmd, held, iters, rounds, cost = (a[keep] for a in out)
    return LoopOutput(
        t=t[keep],
        q=q,
        y=y,
        u_cmd=u_cmd,
        u_applied=act.applied[keep],
        held=held,
        newton_iterations=iters,
        reduction_rounds=rounds,
        servo_cost=cost,
        status=status,
        message=message,
        strategy_info=info,
        controller_time=wall,
        plant_time=float("nan"),
        strategy_calls=int(calls),
        qp_solves=int(qp),
    )


def _outputs(T, n, l, start):
    """The :data:`~reduction.loop.compiled.records.OutputK` of a run of T samples, ``start = (q0, y0)`` at 0."""
    out = OutputK(
        np.full((T, n), np.nan),
        np.full((T, n), np.nan),
        np.full((T, l), np.nan),
        np.zeros((T, l), dtype=np.bool_),
        np.zeros(T, dtype=np.int64),
        np.zeros(T, dtype=np.int64),
        np.zeros(T),
    )
    out.q[0], out.y[0] = start
    return out


def _measurement_failed(code, t, work):
    """``(status, message)`` of a failed reading at ``t`` (s), as the Python loop words them.

    Raises
    ------
    numpy.linalg.LinAlgError
        Where the Python loop raises it: a singular projection of the Kalman estimate.
    """
    if code == compiled.sensing.SINGULAR_PROJECTION:
        raise np.linalg.LinAlgError(f"singular matrix (the estimator's projection at t={t:.6g} s)")
    exc = ReconstructionError(reconstruction_message(code, work.theta.copy()))
    return "measurement_failed", f"at t={t:.6g} s: {exc}"


def _outcome(stage, newton_out, t, strategy):
    """``(status, message)`` of :func:`reduction.loop.compiled.loop.run_loop`'s stage, as the Python loop words them.

    Raises
    ------
    numpy.linalg.LinAlgError
        Where the Python loop raises it: a singular task linearization or
        plant matrix.
    """
    code, iterations, residual = newton_out
    if stage == 0:
        return "ok", ""
    if stage == _loop.FULL_FAILED:
        return "newton_failed", newton_message(code, iterations, residual, t, MAX_ITER)
    if stage == _loop.REDUCED_FAILED:
        msg = newton_message(code, iterations, residual, t, MAX_ITER)
        return "newton_failed", f"reduced step ({strategy.name}): {msg}"
    if stage == _loop.STRATEGY_FAILED:
        return "strategy_failed", (
            f"strategy {strategy.name!r} raised StrategyError: the compiled box QP found no solution at t={t:.6g} s"
        )
    if stage == _loop.PLANT_FAILED:
        return "plant_failed", f"non-finite plant state at t={t:.6g} s"
    where = "task linearization J_56w" if stage == _loop.SINGULAR_TASK else "plant's constraint matrix"
    raise np.linalg.LinAlgError(f"singular matrix ({where} at t={t:.6g} s)")
