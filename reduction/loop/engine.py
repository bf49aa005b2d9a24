"""Which closed loop runs a simulation: the compiled one where it applies, the Python one otherwise.

``engine = "auto"`` runs the compiled loop (:mod:`reduction.loop.compiled.loop`) when
everything in the run has kernels: natural-coordinate models
(:class:`~dynamics.model.NaturalCoordinateModel`, the plant's too), linear
servo constraints (:class:`~dynamics.servo.LinearServo`), a
:class:`~dynamics.plant.Measurement`, and no strategy or a built-in
per-step one (``none``, ``seed``, ``row-drop``, ``wls``, ``qp``); anything
else (plugins, ``lex``, ``sns``, ``mpc``, the offline optimum, other models)
runs the Python loop, which stays the reference.  ``"compiled"`` insists
(and says why it cannot), ``"python"`` never compiles.

In the compiled loop ``qp`` solves its box QP with its own exact active-set
method whatever ``backend`` names: only the active set enters the reduction
(held inputs sit at their bounds, ``S = B_F^T W``), and the backends agree
with it to their tolerance.  Compare backends with ``engine = "python"``.
"""

from __future__ import annotations

import time

import numpy as np

from dynamics import LinearServo, Measurement, NaturalCoordinateModel, compiled
from dynamics.compiled import forget_stale, model_data, newton_message, newton_work
from dynamics.ctc import MAX_ITER, TOL
from dynamics.errors import ParameterError
from dynamics.plant import PROJECTION_ITER

from ..qp import BoxQP
from ..rowdrop import RowDrop
from ..seed import IgnoreLimits, SeedClampPriority
from ..wls import WeightedLeastSquares
from .compiled import loop as _loop
from .compiled import lsq as _lsq_kernels
from .compiled import strategies as sk
from .result import LoopOutput

ENGINES = ("auto", "compiled", "python")
#: The modules of the compiled loop's kernels, which call into one another.
KERNEL_MODULES = (compiled.lu, compiled.inplace, compiled.ctc, _lsq_kernels, sk, _loop)
forget_stale(KERNEL_MODULES)  # before any kernel's first call: a cached one built from older sources compiles anew


def strategy_code(strategy, l):
    """``(code, order, rho)`` of :func:`~reduction.loop.compiled.loop.run_loop` for a strategy, or why it has no kernel.

    Returns
    -------
    tuple or str
        ``order`` is None where the run's priority applies (``row-drop``
        with ``mode = "priority"`` and no ``priority`` of its own).
    """
    order = np.arange(l, dtype=np.int64)
    if strategy is None or type(strategy) is IgnoreLimits:
        return 0, order, 0.0
    kind, params = type(strategy), strategy.params
    if kind is SeedClampPriority:
        return sk.SEED, order, 0.0
    if kind is RowDrop and params["mode"] == "best":
        return sk.ROW_BEST, order, 0.0
    if kind is RowDrop and len(params["priority"]) in (0, l):
        return sk.ROW_PRIO, (np.asarray(params["priority"], dtype=np.int64) if params["priority"] else None), 0.0
    if kind is WeightedLeastSquares:
        return (sk.WLS_AS if params["form"] == "active-set" else sk.WLS_RED), order, 0.0
    if kind is BoxQP:
        return sk.QP, order, float(params["regularization"])
    return f"strategy {strategy.name!r} ({kind.__module__}.{kind.__name__})"


def compiled_reason(setup, strategy):
    """Why the compiled loop cannot run this setup and strategy, or None if it can."""
    for what, obj, cls in (
        ("model", setup.model, NaturalCoordinateModel),
        ("plant model", setup.plant, NaturalCoordinateModel),
        ("servo constraints", setup.servo, LinearServo),
        ("measurement", setup.measurement, Measurement),
    ):
        if type(obj) is not cls:
            return f"{what} {type(obj).__name__} (it needs {cls.__name__})"
    code = strategy_code(strategy, setup.model.l)
    return code if isinstance(code, str) else None


def choose(engine, setup, strategy):
    """``"compiled"`` or ``"python"`` for ``engine`` in :data:`ENGINES`.

    Parameters
    ----------
    engine : str
    setup : RunSetup
    strategy : ReductionStrategy or None

    Raises
    ------
    ParameterError
        For an unknown engine, or ``"compiled"`` where it does not apply.
    """
    if engine not in ENGINES:
        raise ParameterError("engine", f"expected one of {list(ENGINES)}, got {engine!r}")
    if engine == "python":
        return "python"
    reason = compiled_reason(setup, strategy)
    if reason is None:
        return "compiled"
    if engine == "compiled":
        raise ParameterError("engine", f"the compiled loop has no kernels for the {reason}; use 'auto' or 'python'")
    return "python"


def loop_work(n, m, l, m_plant):
    """Work arrays of :func:`reduction.loop.compiled.loop.run_loop` (allocated once per run)."""
    plant = (
        np.empty((m_plant, n)),
        np.empty((n, l)),
        np.empty((n, m_plant)),
        np.empty((m_plant, m_plant)),
        np.empty(n),
        np.empty(m_plant),
        np.empty(m_plant, dtype=np.int64),
    )
    vec = [np.empty(k) for k in (n, n, n, n, m, l, n, m, l)]  # qm, ym, q_last, fy, flam, fu, ry, rlam, ru
    reduction = (np.zeros(l, dtype=np.bool_), np.zeros(l), np.zeros((l, l)))
    previous = (np.zeros(l, dtype=np.bool_), np.zeros(l), np.zeros((l, l)))
    B, X, u_prev, u_clip = np.empty((l, l)), np.empty((n + m, l)), np.zeros(l), np.empty(l)
    return (newton_work(n, m, l), np.empty((9, n)), plant, *vec, B, X, u_prev, u_clip, reduction, previous)


def run_compiled(setup, strategy, start):
    """The closed loop of :func:`reduction.simulate` by :func:`~reduction.loop.compiled.loop.run_loop`.

    Parameters
    ----------
    setup : RunSetup
    strategy : ReductionStrategy or None
    start : tuple ``(q0, y0)``
        The projected initial state (n,) each.

    Returns
    -------
    LoopOutput
    """
    model, plant_model, meas = setup.model, setup.plant, setup.new_measurement()
    n, m, l, n_steps, h = model.n, model.m, model.l, setup.n_steps, setup.h
    T = n_steps + 1
    t = np.arange(T) * h
    r, rd, rdd = setup.servo.reference(t[1:])
    servo_tab = (np.ascontiguousarray(setup.servo.G, dtype=float), r, -rd, -rdd)
    noise = meas.rng.normal(0.0, meas.noise, (n_steps, n)) if meas.noise else np.empty((0, n))
    out = (
        np.full((T, n), np.nan),
        np.full((T, n), np.nan),
        np.full((T, l), np.nan),
        np.zeros((T, l), dtype=np.bool_),
        np.zeros(T, dtype=np.int64),
        np.zeros(T, dtype=np.int64),
        np.zeros(T),
    )
    out[0][0], out[1][0] = start
    priority = np.asarray(setup.priority, dtype=np.int64)
    code, order, rho = strategy_code(strategy, l)
    code = (code, priority if order is None else order, rho)
    gains = (h, setup.P, setup.D, TOL, MAX_ITER, int(setup.plant_substeps), PROJECTION_ITER)
    bounds = (np.array(setup.lower), np.array(setup.upper), np.array(setup.weights), priority)
    w = loop_work(n, m, l, plant_model.m)
    clock = time.perf_counter()
    stage, k_end, newton_out, (calls, qp) = _loop.run_loop(
        model_data(model),
        model_data(plant_model),
        servo_tab,
        gains,
        bounds,
        code,
        (noise, float(meas.quantization), meas.kind == "exact"),
        out,
        w,
    )
    wall = time.perf_counter() - clock
    status, message = _outcome(stage, newton_out, t[min(k_end + 1, n_steps)], strategy)
    keep = slice(0, k_end + 1)
    q, y, u_cmd, held, iters, rounds, cost = (a[keep] for a in out)
    return LoopOutput(
        t=t[keep],
        q=q,
        y=y,
        u_cmd=u_cmd,
        held=held,
        newton_iterations=iters,
        reduction_rounds=rounds,
        servo_cost=cost,
        status=status,
        message=message,
        strategy_info={"qp_solves": {"sum": float(qp), "max": 1.0}} if qp else {},
        controller_time=wall,
        plant_time=float("nan"),
        strategy_calls=int(calls),
        qp_solves=int(qp),
    )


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
