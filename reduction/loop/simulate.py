"""The closed loop: measurement -> CTC step with reduction -> actuator -> plant."""

from __future__ import annotations

import time

import numpy as np

from dynamics import CTCStep, Plant, project
from dynamics.actuator import Actuator
from dynamics.errors import MeasurementError, ParameterError

from ..base import ReductionStrategy, RunContext
from .controller import Controller
from .preview import Preview, nominal_preview
from .result import LoopOutput, SimulationResult
from .setup import RunSetup


def simulate(
    setup: RunSetup,
    strategy: ReductionStrategy | None = None,
    *,
    preview: Preview | None = None,
    engine: str = "auto",
) -> SimulationResult:
    """Run the closed loop of the seed (SEED_CASES.md, "Loop").

    At ``t_{i-1}`` the controller reads the plant, solves the CTC step with
    servo targets at ``t_i`` (reducing it by ``strategy`` when torques
    saturate); the actuator clips the torque to the box (after its delay,
    lag and rate limit, :mod:`dynamics.actuator`) and the plant
    integrates its true dynamics with it held over ``[t_{i-1}, t_i]``.

    Parameters
    ----------
    setup : RunSetup
        Model, servo constraints, initial state, step, duration, gains, box,
        weights, priority, measurement and plant of the run.
    strategy : ReductionStrategy or None
        How to reduce the servo constraints when a torque saturates; None
        ignores the limits (the actuator clips).
    preview : Preview or None
        The nominal linearization along the reference for a strategy with
        ``needs_preview``; computed here when not given (a study passes a
        cached one).
    engine : {"auto", "compiled", "python"}
        Which loop runs it (:mod:`reduction.loop.engine`): ``auto`` the compiled
        one where every part of the run has kernels, else the Python one;
        the result's ``engine`` says which ran.

    Returns
    -------
    SimulationResult
        A numerical failure ends the run early with its status and message;
        the arrays hold the samples up to it.
    """
    from .choice import choose

    if not isinstance(setup, RunSetup):
        raise ParameterError("setup", f"expected a RunSetup, got {type(setup).__name__}")
    if setup.check_path:
        setup.servo.check(setup.model, 0.0, setup.n_steps * setup.h)
    chosen = choose(engine, setup, strategy)
    if strategy is not None and strategy.needs_preview and preview is None:
        preview = nominal_preview(setup, engine="python" if chosen == "python" else "auto")
    if strategy is not None:
        strategy.start(  # its reset(); a StrategyError if that raises
            RunContext(
                h=setup.h,
                P=setup.P,
                D=setup.D,
                lower=setup.lower,
                upper=setup.upper,
                n_steps=setup.n_steps,
                preview=preview,
                rate_limit=setup.known_rates,
            )
        )
    y0 = np.zeros(setup.model.n) if setup.y0 is None else setup.y0
    start = project(setup.plant, np.array(setup.q0), np.array(y0))
    if chosen == "compiled":
        from .engine import run_compiled  # numba: imported by the first compiled run, not by `validate`

        out = run_compiled(setup, strategy, start, preview)
    else:
        out = _python_loop(setup, strategy, preview, start)
    return SimulationResult.of(setup, out, chosen)


def _python_loop(setup, strategy, preview, start):
    """The reference loop, step by step in Python; the :class:`LoopOutput` :func:`run_compiled` also gives."""
    s = setup
    step = CTCStep(s.model, s.servo, s.P, s.D, s.h, friction=s.controller_friction)
    controller = Controller(step, s.lower, s.upper, strategy, s.weights, s.priority, preview, s.known_rates)
    plant, meas, h, n_steps = Plant(s.plant, s.plant_substeps, friction=s.friction), s.new_measurement(), s.h, s.n_steps
    actuator = (s.actuator or Actuator()).start(s.lower, s.upper, h)
    n, l = s.model.n, s.model.l
    T = n_steps + 1
    t = np.arange(T) * h
    if hasattr(s.servo, "tabulate"):
        s.servo.tabulate(t[1:])  # the servo targets of every step, in one evaluation
    q = np.full((T, n), np.nan)
    y = np.full((T, n), np.nan)
    u_cmd = np.full((T, l), np.nan)
    u_applied = np.full((T, l), np.nan)
    held = np.zeros((T, l), dtype=bool)
    iters = np.zeros(T, dtype=int)
    rounds = np.zeros(T, dtype=int)
    cost = np.zeros(T)
    q[0], y[0] = start
    status, message = "ok", ""
    t_ctrl = t_plant = 0.0
    k_end = n_steps
    for k in range(n_steps):
        c0 = time.perf_counter()
        try:
            qm, ym = meas.read(q[k], y[k], h, first=k == 0)
        except MeasurementError as exc:
            status, message, k_end = "measurement_failed", f"at t={t[k]:.6g} s: {exc}", k
            break
        out = controller(qm, ym, t[k + 1])
        if out.ok and hasattr(meas, "command"):
            meas.command((out.y - ym) / h)  # the commanded acceleration, for a model-based estimator
        c1 = time.perf_counter()
        t_ctrl += c1 - c0
        held[k], iters[k], rounds[k], cost[k] = out.held, out.iterations, out.rounds, out.servo_cost
        if not out.ok:
            status, message, k_end = out.status, out.message, k
            break
        u_cmd[k] = out.u
        u_applied[k] = actuator.apply(out.u)
        q[k + 1], y[k + 1] = plant.step(q[k], y[k], u_applied[k], h)
        t_plant += time.perf_counter() - c1
        if not (np.all(np.isfinite(q[k + 1])) and np.all(np.isfinite(y[k + 1]))):
            status, message, k_end = "plant_failed", f"non-finite plant state at t={t[k + 1]:.6g} s", k
            break
    keep = slice(0, k_end + 1)
    return LoopOutput(
        t=t[keep],
        q=q[keep],
        y=y[keep],
        u_cmd=u_cmd[keep],
        u_applied=u_applied[keep],
        held=held[keep],
        newton_iterations=iters[keep],
        reduction_rounds=rounds[keep],
        servo_cost=cost[keep],
        status=status,
        message=message,
        strategy_info={k: {"sum": v[0], "max": v[1]} for k, v in controller.info.items()},
        controller_time=t_ctrl,
        plant_time=t_plant,
        strategy_calls=controller.strategy_calls,
        qp_solves=controller.qp_solves,
    )
