"""The closed loop: measurement -> CTC step with reduction -> actuator -> plant."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from dynamics import ConstrainedModel, CTCStep, LinearServo, Measurement, Plant, actuator_bounds, project

from ..base import ReductionStrategy, RunContext
from .controller import Controller
from .preview import Preview, nominal_preview
from .result import SimulationResult


def simulate(
    model: ConstrainedModel,
    servo: LinearServo,
    q0: ArrayLike,
    y0: ArrayLike | None = None,
    *,
    h: float,
    duration: float,
    P: float,
    D: float,
    limits: float | ArrayLike = np.inf,
    strategy: ReductionStrategy | None = None,
    measurement: str | Measurement = "backward_difference",
    plant_model: ConstrainedModel | None = None,
    plant_substeps: int = 1,
    weights: ArrayLike | None = None,
    priority: Sequence[int] | None = None,
    noise: float = 0.0,
    quantization: float = 0.0,
    seed: int = 0,
    check_path: bool = True,
    preview: Preview | None = None,
    engine: str = "auto",
) -> SimulationResult:
    """Run the closed loop of the seed (SEED_CASES.md, "Loop").

    At ``t_{i-1}`` the controller reads the plant, solves the CTC step with
    servo targets at ``t_i`` (reducing it by ``strategy`` when torques
    saturate); the actuator clips the torque to ``limits`` and the plant
    integrates its true dynamics with it held over ``[t_{i-1}, t_i]``.

    Parameters
    ----------
    model : ConstrainedModel
        The controller's model (and the plant's, unless ``plant_model``).
    servo : servo-constraint object
    q0, y0 : ndarray, shape (n,)
        Initial state (m, m/s); ``y0`` defaults to rest.  It is projected
        onto the constraints first (a state given to 8 digits violates
        ``phi = 0`` by ~1e-9).
    h : float
        Controller time step (s).
    duration : float
        Simulated time (s).
    P, D : float
        Gains (1/s^2, 1/s).
    limits : float or array (l,)
        Actuator limits ``|u_j| <= limits_j`` (N m); ``inf`` for none.
    strategy : ReductionStrategy or None
    measurement : str or Measurement
    plant_model : ConstrainedModel or None
        True system, for model-mismatch studies.
    plant_substeps : int
        RK4 substeps per controller step.
    weights, priority : servo row weights (l,) and priority order
    noise, quantization : float
        Position measurement noise (m, standard deviation) and quantization
        step (m), with ``seed``; ignored when ``measurement`` is a
        :class:`Measurement`.
    check_path : bool
        Refuse, before running, a path outside the workspace
        (:class:`~dynamics.errors.WorkspaceError`).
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
    from .engine import choose, run_compiled  # numba: imported by the first run, not by `validate`

    n_steps = int(round(duration / h))
    if check_path:
        servo.check(model, 0.0, n_steps * h)
    lower, upper = actuator_bounds(limits, model.l)
    plant = Plant(plant_model or model, plant_substeps)
    meas = measurement if isinstance(measurement, Measurement) else Measurement(measurement, noise, quantization, seed)
    chosen = choose(engine, model, servo, plant.model, strategy, meas)
    if strategy is not None and strategy.needs_preview and preview is None:
        preview = nominal_preview(model, servo, q0, h=h, P=P, D=D, n_steps=n_steps)
    if strategy is not None:
        strategy.reset(
            RunContext(h=float(h), P=float(P), D=float(D), lower=lower, upper=upper, n_steps=n_steps, preview=preview)
        )
    n, l = model.n, model.l
    start = project(plant.model, np.asarray(q0, float), np.zeros(n) if y0 is None else np.asarray(y0, float))
    weights = np.ones(l) if weights is None else np.asarray(weights, dtype=float)
    priority = tuple(range(l)) if priority is None else tuple(int(p) for p in priority)
    if chosen == "compiled":
        out = run_compiled(
            model,
            servo,
            plant.model,
            strategy,
            meas,
            start,
            h,
            n_steps,
            P,
            D,
            (lower, upper, weights, priority),
            plant_substeps,
        )
    else:
        controller = Controller(CTCStep(model, servo, P, D, h), lower, upper, strategy, weights, priority, preview)
        out = _python_loop(controller, plant, meas, servo, start, h, n_steps, lower, upper)
    return SimulationResult(
        servo_error=servo.errors(out["q"], out["t"]),
        u=np.clip(out["u_cmd"], lower, upper),
        lower=lower,
        upper=upper,
        input_names=tuple(model.input_names),
        servo_names=tuple(servo.names),
        engine=chosen,
        **out,
    )


def _python_loop(controller, plant, meas, servo, start, h, n_steps, lower, upper):
    """The reference loop, step by step in Python; returns the fields of :func:`reduction.loop.engine.run_compiled`."""
    n, l = controller.step.n, controller.step.l
    T = n_steps + 1
    t = np.arange(T) * h
    if hasattr(servo, "tabulate"):
        servo.tabulate(t[1:])  # the servo targets of every step, in one evaluation
    q = np.full((T, n), np.nan)
    y = np.full((T, n), np.nan)
    u_cmd = np.full((T, l), np.nan)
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
        qm, ym = meas.read(q[k], y[k], h, first=k == 0)
        out = controller(qm, ym, t[k + 1])
        c1 = time.perf_counter()
        t_ctrl += c1 - c0
        held[k], iters[k], rounds[k], cost[k] = out.held, out.iterations, out.rounds, out.servo_cost
        if not out.ok:
            status, message, k_end = out.status, out.message, k
            break
        u_cmd[k] = out.u
        q[k + 1], y[k + 1] = plant.step(q[k], y[k], np.clip(out.u, lower, upper), h)
        t_plant += time.perf_counter() - c1
        if not (np.all(np.isfinite(q[k + 1])) and np.all(np.isfinite(y[k + 1]))):
            status, message, k_end = "plant_failed", f"non-finite plant state at t={t[k + 1]:.6g} s", k
            break
    keep = slice(0, k_end + 1)
    return dict(
        t=t[keep],
        q=q[keep],
        y=y[keep],
        u_cmd=u_cmd[keep],
        held=held[keep],
        newton_iterations=iters[keep],
        reduction_rounds=rounds[keep],
        servo_cost=cost[keep],
        status=status,
        message=message,
        strategy_info={k: {"sum": v[0], "max": v[1]} for k, v in controller.info.items()},
        timings={
            "controller": t_ctrl,
            "plant": t_plant,
            "strategy_calls": controller.strategy_calls,
            "qp_solves": controller.qp_solves,
        },
    )
