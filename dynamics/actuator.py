"""Actuator dynamics between the controller's command and the plant.

Each step ``k`` the controller commands ``c_k`` (N m, l inputs); the
actuator holds the torque ``u_k`` over ``[t_k, t_{k+1}]``:

1. the command saturates at the magnitude limits, ``[lower, upper]``;
2. it arrives ``d = delay_steps`` steps late: ``c_{k-d}``;
3. a slew-rate limiter lets it change by at most ``r h`` a step
   (``r = rate_limit``): ``v_k = clip(c_{k-d}, v_{k-1} - r h, v_{k-1} + r h)``;
4. a first-order lag of time constant ``tau`` (``tau dx/dt = v - x``, the
   drive's bandwidth) with ``v_k`` held over the step; the plant gets the
   lag's mean over the step, which has the exact impulse
   ``int u dt`` of the continuous torque:
   ``u_k = v_k + (x_k - v_k) (tau / h) (1 - e^{-h/tau})``, and
   ``x_{k+1} = v_k + (x_k - v_k) e^{-h/tau}``.

The mean of a lag is a positive average of its inputs, so ``u`` stays in
the box and changes by at most ``r h`` a step too: the rate limit holds
for the applied torque exactly.  ``tau = 0`` is no lag, ``r = inf`` no
rate limit, ``d = 0`` no delay; with all three the actuator is the seed's
ideal torque source that clips.  The run starts with the actuator holding
the first command (the arm was held at its initial state before
``t = 0``): the delay line and the lag start at it.

``known`` says whether the controller knows the rate limit: then the box
its strategies see at step ``k`` is the reachable one,
``[max(lower, u_prev - r h), min(upper, u_prev + r h)]`` around its
previous command (:attr:`reduction.base.ServoTask.lower`); else it plans
with the magnitude box alone and the actuator enforces the rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError


def _per_input(value, name, l, low, expected):
    """``value`` broadcast to (l,) float, each ``>= low`` (``> low`` if ``low`` is 0 for a rate)."""
    a = np.asarray(value, dtype=float)
    if a.ndim > 1 or a.size not in (1, l):
        raise ParameterError(name, f"expected one number or {l} (one per input), got {value!r}")
    a = np.broadcast_to(a, (l,)).copy()
    if np.any(np.isnan(a)) or np.any(a < low) or (name == "rate_limit" and np.any(a <= 0)):
        raise ParameterError(name, f"expected {expected}, got {value!r}")
    return a


@dataclass(frozen=True)
class Actuator:
    """Delay, first-order lag and rate limit of the torque sources (module text).

    Parameters
    ----------
    delay_steps : int
        Controller steps between a command and its torque (>= 0).
    rate_limit : float or sequence (l,)
        Largest torque rate ``|du/dt|`` (N m/s, > 0; ``inf`` for none).
    time_constant : float or sequence (l,)
        Lag ``tau`` (s, >= 0; 0 for none).
    known : bool
        The controller knows the rate limit (its strategies see the reachable box).
    """

    delay_steps: int = 0
    rate_limit: float | tuple = np.inf
    time_constant: float | tuple = 0.0
    known: bool = True

    def __post_init__(self):
        d = self.delay_steps
        if isinstance(d, bool) or not isinstance(d, int | np.integer) or not 0 <= d <= 1000:
            raise ParameterError("delay_steps", f"expected an integer from 0 to 1000, got {d!r}")
        if not isinstance(self.known, bool | np.bool_):
            raise ParameterError("known", f"expected true or false, got {self.known!r}")
        for name in ("rate_limit", "time_constant"):
            value = getattr(self, name)
            if np.ndim(value):
                object.__setattr__(self, name, tuple(float(v) for v in np.ravel(value)))

    @property
    def is_ideal(self) -> bool:
        """No delay, lag or rate limit: the seed's clipping torque source."""
        return self.delay_steps == 0 and np.all(np.isinf(self.rate_limit)) and not np.any(self.time_constant)

    def rates(self, l) -> np.ndarray:
        """The rate limit per input (l,) (N m/s, ``inf`` where none)."""
        return _per_input(self.rate_limit, "rate_limit", l, 0.0, "rates > 0 (N m/s) or inf")

    def lags(self, l) -> np.ndarray:
        """The time constant per input (l,) (s)."""
        tau = _per_input(self.time_constant, "time_constant", l, 0.0, "time constants >= 0 (s), finite")
        if not np.all(np.isfinite(tau)):
            raise ParameterError("time_constant", f"expected finite time constants (s), got {self.time_constant!r}")
        return tau

    def check(self, l, h):
        """Refuse parameters that do not fit ``l`` inputs (the per-input lists); ``h`` (s) the step."""
        self.rates(l)
        self.lags(l)

    def known_rates(self, l) -> np.ndarray | None:
        """The rate limit the controller is told (l,), or None if it plans blind or there is none."""
        r = self.rates(l)
        return r if self.known and np.any(np.isfinite(r)) else None

    def start(self, lower, upper, h) -> ActuatorState:
        """The actuator's state for a run with the box ``lower``, ``upper`` (l,) (N m) and step ``h`` (s)."""
        return ActuatorState(self, np.asarray(lower, float), np.asarray(upper, float), float(h))


class ActuatorState:
    """The actuator during a run: its delay line and last torque (see :class:`Actuator`).

    Parameters
    ----------
    actuator : Actuator
    lower, upper : ndarray (l,)
        Magnitude limits (N m).
    h : float
        Controller step (s).
    """

    def __init__(self, actuator, lower, upper, h):
        l = lower.size
        self.lower, self.upper, self.d = lower, upper, actuator.delay_steps
        self.step_rate = actuator.rates(l) * h  # largest change a step (N m)
        tau = actuator.lags(l)
        lag = tau > 0
        ratio = np.where(lag, h / np.where(lag, tau, 1.0), np.inf)
        self.decay = np.where(lag, np.exp(-ratio), 0.0)  # x over a step
        self.mean = np.where(lag, -np.expm1(-ratio) / ratio, 0.0)  # x - v's mean over a step, relative to its start
        self.line, self.v, self.x = [], None, None

    def apply(self, command):
        """The torque (l,) (N m) held over this step, given this step's command (l,) (N m)."""
        c = np.clip(np.asarray(command, dtype=float), self.lower, self.upper)
        if self.v is None:  # the first command: already held, and filling the delay line
            self.line, self.v, self.x = [c] * self.d, c, c
            return c.copy()
        self.line.append(c)
        c = self.line.pop(0)
        v = np.clip(c, self.v - self.step_rate, self.v + self.step_rate)
        gap = self.x - v
        u = v + gap * self.mean
        self.v, self.x = v, v + gap * self.decay
        return np.clip(u, self.lower, self.upper)


def reachable_box(lower, upper, u_prev, step_rate):
    """The box ``[max(lower, u_prev - r h), min(upper, u_prev + r h)]`` (l,) a rate limit leaves a step.

    Parameters
    ----------
    lower, upper, u_prev : ndarray (l,)
        Magnitude limits and the previous torque (N m).
    step_rate : ndarray (l,)
        ``rate_limit * h`` (N m; ``inf`` where none).
    """
    return np.maximum(lower, u_prev - step_rate), np.minimum(upper, u_prev + step_rate)
