"""The controller: the CTC step with the seed's reduction rounds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.actuator import reachable_box
from dynamics.errors import StrategyError

from ..base import BOUND_TOL, ServoTask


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
    #: The step's predicted velocity ``y_i`` (n,) (m/s), None where the step failed.
    y: np.ndarray | None = None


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
    preview : reduction.Preview or None
        Handed to strategies with ``needs_preview``.
    rate_limit : ndarray, shape (l,), or None
        The actuators' rate limit the controller knows (N m/s, ``inf`` where
        none): each step's box is then the one reachable from the previous
        command (:func:`dynamics.actuator.reachable_box`); None: the
        magnitude box every step.
    """

    def __init__(self, step, lower, upper, strategy=None, weights=None, priority=None, preview=None, rate_limit=None):
        l = step.l
        self.step, self.limit_lower, self.limit_upper = step, lower, upper
        self.lower, self.upper = lower, upper  # this step's box
        self.rate_limit = None if rate_limit is None else np.asarray(rate_limit, dtype=float)
        self._first = True
        self.strategy = strategy if strategy is not None and strategy.handles_limits else None
        self.weights = np.ones(l) if weights is None else np.asarray(weights, dtype=float)
        self.priority = tuple(range(l)) if priority is None else tuple(int(p) for p in priority)
        self.preview = preview
        self.guess = None
        self.u_prev = np.zeros(l)
        self.strategy_calls = 0
        self.qp_solves = 0
        self.info = {}

    def __call__(self, q0, y0, t):
        """Torque to apply over ``[t_{i-1}, t_i]`` from the state read at ``t_{i-1}``."""
        ctc = self.step
        if self.rate_limit is not None and not self._first:
            self.lower, self.upper = reachable_box(
                self.limit_lower, self.limit_upper, self.u_prev, self.rate_limit * ctc.h
            )
        self._first = False
        full = ctc.solve(q0, y0, t, self.guess)
        if not full.converged:
            return ControlOutput(
                full.u, np.zeros(ctc.l, bool), full.iterations, 0, False, full.message, "newton_failed"
            )
        self.guess = (full.y, full.lam, full.u)
        calls = self.strategy is not None and (
            self.strategy.every_step or outside_bounds(full.u, self.lower, self.upper)
        )
        out, held, iterations, rounds, failure = full, np.zeros(ctc.l, dtype=bool), full.iterations, 0, None
        if calls:
            out, held, iterations, rounds, failure = self._reduce(q0, y0, t, full)
        if failure is not None:
            return failure
        self.u_prev = np.clip(out.u, self.lower, self.upper)
        cost = self.servo_cost(q0, y0, t, out) if out is not full else 0.0
        return ControlOutput(out.u, held, iterations, rounds, True, servo_cost=cost, y=out.y)

    def _reduce(self, q0, y0, t, full):
        """The seed's loop: ask the strategy, solve the reduced step, again while a free torque leaves the box.

        Returns ``(step, held, iterations, rounds, failure)``, ``failure`` a
        failed :class:`ControlOutput` or ``None``.
        """
        ctc = self.step
        B, X = ctc.task_linearization(q0, y0, t, full)
        context = self._task_context(q0, y0, t, full)
        out, held, iterations, rounds, previous = full, np.zeros(ctc.l, dtype=bool), full.iterations, 0, None
        for rounds in range(1, ctc.l + 1):
            task = ServoTask(
                B=B,
                u_star=full.u,
                u_trial=out.u,
                lower=self.lower,
                upper=self.upper,
                weights=self.weights,
                priority=self.priority,
                u_prev=self.u_prev,
                held=held,
                held_values=out.u,
                t=t,
                round=rounds - 1,
                rate_limit=self.rate_limit,
                **context,
            )
            self.strategy_calls += 1
            try:
                red = self.strategy(task)
            except StrategyError as exc:
                return (
                    out,
                    held,
                    iterations,
                    rounds,
                    ControlOutput(out.u, held, iterations, rounds, False, str(exc), "strategy_failed"),
                )
            self._record(red.info)
            if red.same_as(previous) or (previous is None and red.is_identity):
                break
            start = ctc.predicted_start(full, X, B, red.held, red.values, red.S)  # the linear prediction
            out = ctc.solve(q0, y0, t, start, red.held, red.values, red.S)
            iterations += out.iterations
            if not out.converged:
                msg = f"reduced step ({self.strategy.name}): {out.message}"
                return (
                    out,
                    red.held,
                    iterations,
                    rounds,
                    ControlOutput(out.u, red.held, iterations, rounds, False, msg, "newton_failed"),
                )
            held, previous = red.held, red
            if not outside_bounds(out.u[~held], self.lower[~held], self.upper[~held]):
                break
        return out, held, iterations, rounds, None

    def _task_context(self, q0, y0, t, full):
        """The fields of :class:`ServoTask` that describe the step rather than the round."""
        ctc, servo = self.step, self.step.servo
        h = ctc.h
        t0 = t - h
        alpha_des = servo.jacobian(full.q, t) @ (full.y - y0) / h  # eq. 7 holds at u*
        e0, c0, _ = servo.terms(q0, t0)
        return dict(
            input_names=ctc.model.input_names,
            servo_names=servo.names,
            e0=e0,
            edot0=servo.jacobian(q0, t0) @ y0 + c0,
            alpha_des=alpha_des,
            h=h,
            P=ctc.P,
            D=ctc.D,
            step=int(round(t / h)) - 1,
            preview=self.preview if self.strategy.needs_preview else None,
        )

    def _record(self, info):
        """Keep the numbers of ``Reduction.info``: ``qp_solves`` and, per key, sum and max over the run."""
        self.qp_solves += int(info.get("qp_solves", 0))
        for key, value in info.items():
            if isinstance(value, (bool, int, float, np.number)) and np.isfinite(value):
                total, peak = self.info.get(key, (0.0, -np.inf))
                self.info[key] = (total + float(value), max(peak, float(value)))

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
