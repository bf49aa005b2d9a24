"""The closed loop: measurement -> CTC step with reduction -> actuator -> plant."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from reduction.base import BOUND_TOL, ServoTask
from reduction.errors import StrategyError

from .ctc import CTCStep
from .plant import Measurement, Plant, actuator_bounds, project


@dataclass(frozen=True, eq=False)
class ControlOutput:
    """One controller decision: the commanded torque and how it was found."""

    u: np.ndarray
    held: np.ndarray
    iterations: int
    rounds: int
    ok: bool
    message: str = ""
    status: str = "ok"
    servo_cost: float = 0.0


class Controller:
    """CTC with actuator-saturation handling by a reduction strategy.

    Parameters
    ----------
    step : dynamics.ctc.CTCStep
    lower, upper : ndarray, shape (l,)
        Torque bounds (N m) the controller is told about.
    strategy : reduction.ReductionStrategy or None
        ``None`` or a strategy with ``handles_limits = False`` commands the
        unconstrained torque ``u*``.
    weights : ndarray, shape (l,)
        Servo row weights handed to the strategy.
    priority : sequence of int
        Servo rows, most important first.
    """

    def __init__(self, step, lower, upper, strategy=None, weights=None, priority=None):
        l = step.l
        self.step, self.lower, self.upper = step, lower, upper
        self.strategy = strategy if strategy is not None and strategy.handles_limits else None
        self.weights = np.ones(l) if weights is None else np.asarray(weights, dtype=float)
        self.priority = tuple(range(l)) if priority is None else tuple(int(p) for p in priority)
        self.guess = None
        self.u_prev = np.zeros(l)
        self.strategy_calls = 0
        self.qp_solves = 0

    def __call__(self, q0, y0, t):
        """Torque to apply over ``[t_{i-1}, t_i]`` from the state read at ``t_{i-1}``."""
        ctc = self.step
        full = ctc.solve(q0, y0, t, self.guess)
        if not full.converged:
            return ControlOutput(full.u, np.zeros(ctc.l, bool), full.iterations, 0, False, full.message, "newton_failed")
        self.guess = (full.y, full.lam, full.u)
        out = full
        held = np.zeros(ctc.l, dtype=bool)
        iterations, rounds = full.iterations, 0
        if self.strategy is not None and outside_bounds(full.u, self.lower, self.upper):
            B = ctc.servo_sensitivity(q0, y0, t, full)
            previous = None
            for rounds in range(1, ctc.l + 1):
                task = ServoTask(
                    B=B, u_star=full.u, u_trial=out.u, lower=self.lower, upper=self.upper,
                    weights=self.weights, priority=self.priority, u_prev=self.u_prev,
                    held=held, held_values=out.u, t=t, round=rounds - 1,
                    input_names=ctc.model.input_names, servo_names=ctc.servo.names,
                )
                self.strategy_calls += 1
                try:
                    red = self.strategy(task)
                except StrategyError as exc:
                    return ControlOutput(out.u, held, iterations, rounds, False, str(exc), "strategy_failed")
                self.qp_solves += int(red.info.get("qp_solves", 0))
                if red.same_as(previous) or (previous is None and red.is_identity):
                    break
                out = ctc.solve(q0, y0, t, (full.y, full.lam, full.u), red.held, red.values, red.S)
                iterations += out.iterations
                if not out.converged:
                    msg = f"reduced step ({self.strategy.name}): {out.message}"
                    return ControlOutput(out.u, red.held, iterations, rounds, False, msg, "newton_failed")
                held, previous = red.held, red
                if not outside_bounds(out.u[~held], self.lower[~held], self.upper[~held]):
                    break
        self.u_prev = np.clip(out.u, self.lower, self.upper)
        cost = self.servo_cost(q0, y0, t, out) if out is not full else 0.0
        return ControlOutput(out.u, held, iterations, rounds, True, servo_cost=cost)

    def servo_cost(self, q0, y0, t, step):
        """Weighted servo error ``sum_j w_j R7_j^2`` ((m/s^2)^2) of a step's solution.

        ``R7`` are the l rows of eq. 7 at the solution: zero when every row
        holds (classical CTC), what the reduction gave up otherwise.
        """
        r = self.step.servo_residual(q0, y0, t, step)
        return float(np.sum(self.weights * r * r))


def outside_bounds(u, lower, upper):
    """Whether any torque of ``u`` leaves ``[lower, upper]`` by more than ``BOUND_TOL``."""
    return u.size > 0 and ((u - upper).max() > BOUND_TOL or (lower - u).max() > BOUND_TOL)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of a closed-loop run, time-major.

    Sample k is the state at ``t[k]``; the torques of sample k are applied
    over ``[t[k], t[k+1]]`` (NaN at the last sample).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time (s).
    q, y : ndarray, shape (T, n)
        Plant positions (m) and velocities (m/s).
    servo_error : ndarray, shape (T, l)
        ``phi_s(q(t), t)`` of the plant (m).
    u_cmd : ndarray, shape (T, l)
        Torques the controller computed, before clipping (N m).
    u : ndarray, shape (T, l)
        Torques applied by the actuator (N m).
    held : ndarray of bool, shape (T, l)
        Inputs the strategy held.
    newton_iterations : ndarray of int, shape (T,)
        Newton iterations of the step (all rounds).
    reduction_rounds : ndarray of int, shape (T,)
        Strategy calls of the step.
    servo_cost : ndarray, shape (T,)
        Weighted servo error ``sum_j w_j R7_j^2`` ((m/s^2)^2) of the
        controller's solution: 0 where all servo rows hold.
    lower, upper : ndarray, shape (l,)
        Actuator bounds (N m).
    status : str
        ``"ok"``, ``"newton_failed"``, ``"strategy_failed"`` or ``"plant_failed"``.
    message : str
    input_names, servo_names : tuple of str
    timings : dict
        Wall time (s) of ``controller`` and ``plant``.
    """

    t: np.ndarray
    q: np.ndarray
    y: np.ndarray
    servo_error: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    held: np.ndarray
    newton_iterations: np.ndarray
    reduction_rounds: np.ndarray
    servo_cost: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    status: str
    message: str
    input_names: tuple
    servo_names: tuple
    timings: dict = field(default_factory=dict)

    @property
    def success(self):
        return self.status == "ok"

    def to_frame(self):
        """A wide ``pandas.DataFrame`` indexed by ``t``: s1.., u1.., u1_cmd.., held1.., q1.., y1.."""
        import pandas as pd

        cols = {}
        for j, name in enumerate(self.servo_names):
            cols[name] = self.servo_error[:, j]
        for j in range(self.u.shape[1]):
            cols[f"u{j + 1}"] = self.u[:, j]
            cols[f"u{j + 1}_cmd"] = self.u_cmd[:, j]
            cols[f"held{j + 1}"] = self.held[:, j]
        for j in range(self.q.shape[1]):
            cols[f"q{j + 1}"] = self.q[:, j]
            cols[f"y{j + 1}"] = self.y[:, j]
        cols["newton_iterations"] = self.newton_iterations
        cols["servo_cost"] = self.servo_cost
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))


def simulate(
    model,
    servo,
    q0,
    y0=None,
    *,
    h,
    duration,
    P,
    D,
    limits=np.inf,
    strategy=None,
    measurement="backward_difference",
    plant_model=None,
    plant_substeps=1,
    weights=None,
    priority=None,
    noise=0.0,
    quantization=0.0,
    seed=0,
    check_path=True,
):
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
        (:class:`~reduction.errors.WorkspaceError`).

    Returns
    -------
    SimulationResult
        A numerical failure ends the run early with its status and message;
        the arrays hold the samples up to it.
    """
    n_steps = int(round(duration / h))
    if check_path:
        servo.check(model, 0.0, n_steps * h)
    lower, upper = actuator_bounds(limits, model.l)
    ctc = CTCStep(model, servo, P, D, h)
    controller = Controller(ctc, lower, upper, strategy, weights, priority)
    plant = Plant(plant_model or model, plant_substeps)
    meas = measurement if isinstance(measurement, Measurement) else Measurement(measurement, noise, quantization, seed)

    n, l = model.n, model.l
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
    q[0], y[0] = project(plant.model, np.asarray(q0, float), np.zeros(n) if y0 is None else np.asarray(y0, float))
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
    u_cmd = u_cmd[keep]
    return SimulationResult(
        t=t[keep],
        q=q[keep],
        y=y[keep],
        servo_error=servo.errors(q[keep], t[keep]),
        u_cmd=u_cmd,
        u=np.clip(u_cmd, lower, upper),
        held=held[keep],
        newton_iterations=iters[keep],
        reduction_rounds=rounds[keep],
        servo_cost=cost[keep],
        lower=lower,
        upper=upper,
        status=status,
        message=message,
        input_names=tuple(model.input_names),
        servo_names=tuple(servo.names),
        timings={"controller": t_ctrl, "plant": t_plant, "strategy_calls": controller.strategy_calls,
                 "qp_solves": controller.qp_solves},
    )
