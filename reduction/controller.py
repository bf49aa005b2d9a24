"""The controller: the CTC step with the seed's reduction rounds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.errors import StrategyError

from .base import BOUND_TOL, ServoTask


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
