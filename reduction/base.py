"""The contract between the CTC core and a reduction strategy.

When the unconstrained CTC torque ``u*`` leaves the torque box, the core hands
the strategy a :class:`ServoTask` (the task linearization ``B = d r_s/d u`` at
``u*``, bounds, row weights and priorities, what is already held) and receives
a :class:`Reduction`: the inputs to hold with their values and the matrix
``S`` (l_c, l) that turns the servo constraints ``phi_s`` (l) into
``phi_sc = S phi_s`` (l_c), l_c being the number of free inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from dynamics.errors import ParameterError, StrategyError
from dynamics.tolerances import BOUND_TOL

from .guards import kind_mismatch, raised, range_mismatch, read_only, typed_arrays


@dataclass(frozen=True, eq=False)
class Preview:
    """Nominal torque and task linearization on the step grid (computed by :mod:`reduction.loop.preview`).

    Attributes
    ----------
    t : ndarray, shape (K,)
        ``t_i = (k + 1) h`` (s): the time the step ``k`` targets.
    u_ref : ndarray, shape (K, l)
        Unconstrained CTC torque along the reference (N m).
    B_ref : ndarray, shape (K, l, l)
        ``d r_s / d u`` along the reference ((m/s^2) per N m).
    h : float
        Step (s).
    """

    t: np.ndarray
    u_ref: np.ndarray
    B_ref: np.ndarray
    h: float

    def __post_init__(self):
        read_only(self)  # one preview is shared by the runs of a study (a worker's cache)

    def window(self, step: int, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``u_ref`` (count, l) and ``B_ref`` (count, l, l) from ``step`` on, the last sample repeated past the end."""
        idx = np.minimum(np.arange(step, step + count), self.t.size - 1)
        return self.u_ref[idx], self.B_ref[idx]


@dataclass(frozen=True, eq=False)
class ServoTask:
    """What a strategy sees at one saturated step.

    Attributes
    ----------
    B : ndarray, shape (l, l)
        ``d r_s / d u`` at ``u_star``: sensitivity of the servo rows of eq. 7
        (m/s^2) to the inputs (N m), eqs. 4-6 solved for each ``u``.
    u_star : ndarray, shape (l,)
        Unconstrained CTC torque (all l rows of eq. 7 hold), N m.
    u_trial : ndarray, shape (l,)
        Torque of the latest reduced solve (``u_star`` in round 0), N m.
    lower, upper : ndarray, shape (l,)
        Torque bounds of this step (N m); ``-inf``/``inf`` where unbounded.
        Where the controller knows a rate limit (``rate_limit``), the box
        the actuator can reach in the step: the magnitude limits intersected
        with ``u_prev +- rate_limit h``.
    weights : ndarray, shape (l,)
        Servo row weights (>= 0).
    priority : tuple of int
        Servo row indices, most important first.
    u_prev : ndarray, shape (l,)
        Torque applied in the previous step (N m).
    held : ndarray of bool, shape (l,)
        Inputs held by the previous round's reduction.
    held_values : ndarray, shape (l,)
        Their values (N m); meaningless where not held.
    t : float
        Time of the step, ``t_i`` (s).
    round : int
        0 for the first call of a step, then 1, 2, ... (at most l - 1).
    input_names, servo_names : tuple of str
    e0 : ndarray, shape (l,)
        Measured servo error ``phi_s(q_{i-1}, t_{i-1})`` (m).
    edot0 : ndarray, shape (l,)
        Its rate ``G_q y_{i-1} + c(t_{i-1})`` (m/s).
    alpha_des : ndarray, shape (l,)
        Commanded task acceleration of eq. 7 at the ``u_star`` solution,
        ``-(G_q' y + c' + D (G_q y + c) + P phi_s)`` (m/s^2).
    h : float
        Controller time step (s).
    P, D : float
        Servo gains (1/s^2, 1/s).
    step : int
        Step index: the step from ``t_{i-1} = step h`` to ``t_i``.
    preview : Preview or None
        The nominal linearization along the reference, for strategies with
        ``needs_preview = True``; ``None`` otherwise.
    rate_limit : ndarray, shape (l,), or None
        The actuators' torque rate limit the controller knows (N m/s,
        ``inf`` where none; :mod:`dynamics.actuator`); None if it knows none.
    """

    B: np.ndarray
    u_star: np.ndarray
    u_trial: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    weights: np.ndarray
    priority: tuple
    u_prev: np.ndarray
    held: np.ndarray
    held_values: np.ndarray
    t: float = 0.0
    round: int = 0
    input_names: tuple = ()
    servo_names: tuple = ()
    e0: np.ndarray | None = None
    edot0: np.ndarray | None = None
    alpha_des: np.ndarray | None = None
    h: float = 0.0
    P: float = 0.0
    D: float = 0.0
    step: int = 0
    preview: Preview | None = None
    rate_limit: np.ndarray | None = None

    def __post_init__(self):
        read_only(self)  # a strategy reads the loop's arrays; writing into them would change the run

    @property
    def l(self) -> int:
        return self.u_star.size

    @property
    def kappa(self) -> float:
        """``1 + h D + h^2 P``: eq. 7's residual is ``kappa`` times the task acceleration error."""
        return 1.0 + self.h * self.D + self.h * self.h * self.P

    @property
    def saturated(self) -> bool:
        """Whether a free input of ``u_trial`` leaves its bounds."""
        return bool(self.violating().any())

    def clamped(self, u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Hold, besides the held inputs, every free input violating its bounds.

        Returns ``(held, values)``: the new held mask (l,) and the held
        values (l,), a new one at the bound it crossed.
        """
        u = self.u_trial if u is None else u
        held = self.held | self.violating(u)
        values = np.where(self.held, self.held_values, np.clip(u, self.lower, self.upper))
        return held, values

    def predicted(self, held: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Least-squares torque of the linearized task with ``held`` fixed.

        Minimises ``||W^(1/2) B (u - u_star)||^2`` over the free inputs with
        ``u[held] = values[held]``; returns ``u`` (l,).
        """
        u = np.where(held, values, self.u_star)
        free = ~held
        if free.any() and held.any():
            w = np.sqrt(self.weights)[:, None]
            rhs = -(w * self.B[:, held]) @ (values[held] - self.u_star[held])
            u[free] += np.linalg.lstsq(w * self.B[:, free], rhs, rcond=None)[0]
        return u

    def cost(self, u: np.ndarray) -> float:
        """Weighted linearized servo error ``||W^(1/2) B (u - u_star)||^2`` ((m/s^2)^2)."""
        r = self.B @ (u - self.u_star)
        return float(np.sum(self.weights * r * r))

    def violating(self, u: np.ndarray | None = None, held: np.ndarray | None = None) -> np.ndarray:
        """Mask (l,) of inputs not ``held`` (the task's by default) whose torque ``u`` is outside its bounds."""
        u = self.u_trial if u is None else u
        held = self.held if held is None else held
        return ~held & ((u > self.upper + BOUND_TOL) | (u < self.lower - BOUND_TOL))


@dataclass(frozen=True, eq=False)
class Reduction:
    """A strategy's answer.

    Attributes
    ----------
    held : ndarray of bool, shape (l,)
        Inputs fixed at ``values``.
    values : ndarray, shape (l,)
        Held torques (N m); entries of free inputs are ignored.
    S : ndarray, shape (l_c, l)
        Reduction matrix, ``phi_sc = S phi_s``; ``l_c = (~held).sum()``.
    info : dict
        Free-form diagnostics (e.g. ``{"qp_solves": 1}``).
    """

    held: np.ndarray
    values: np.ndarray
    S: np.ndarray
    info: dict = field(default_factory=dict)

    @classmethod
    def keep_all(cls, l: int) -> Reduction:
        """No input held, ``S = I``: the classical CTC step."""
        return cls(np.zeros(l, dtype=bool), np.zeros(l), np.eye(l))

    @classmethod
    def keep_rows(cls, held: ArrayLike, values: ArrayLike, rows: Sequence[int], l: int) -> Reduction:
        """Hold ``held`` at ``values`` and keep the servo rows ``rows``."""
        return cls(np.asarray(held, dtype=bool), np.asarray(values, dtype=float), np.eye(l)[list(rows)])

    @property
    def is_identity(self) -> bool:
        """No input held and ``S = I``."""
        return (
            not self.held.any()
            and self.S.shape[0] == self.S.shape[1]
            and np.array_equal(self.S, np.eye(self.S.shape[0]))
        )

    def same_as(self, other: Reduction | None) -> bool:
        """Same held inputs, held values and ``S``."""
        return (
            other is not None
            and np.array_equal(self.held, other.held)
            and np.array_equal(self.values[self.held], other.values[other.held])
            and self.S.shape == other.S.shape
            and np.array_equal(self.S, other.S)
        )


@dataclass(frozen=True, eq=False)
class RunContext:
    """What a strategy may know of a run before it starts (see :meth:`ReductionStrategy.reset`).

    Attributes
    ----------
    h : float
        Controller time step (s).
    P, D : float
        Servo gains (1/s^2, 1/s).
    lower, upper : ndarray, shape (l,)
        Torque bounds (N m).
    n_steps : int
        Steps of the run.
    preview : Preview or None
        For strategies with ``needs_preview``.
    rate_limit : ndarray, shape (l,), or None
        The torque rate limit the controller knows (N m/s, ``inf`` where
        none), or None.
    """

    h: float
    P: float
    D: float
    lower: np.ndarray
    upper: np.ndarray
    n_steps: int
    preview: Preview | None = None
    rate_limit: np.ndarray | None = None


class ReductionStrategy:
    """Base class of reduction strategies.

    A subclass provides:

    1. ``name``: the registry key used in study specs;
    2. ``parameters``: a dict of defaults that studies may sweep; the
       constructor accepts exactly these keywords (``choices`` may list the
       allowed values of some, ``ranges`` the ``(low, high)`` of some
       numbers, finite and within: checked here, before anything runs);
    3. ``reduce(task) -> Reduction``: the strategy's mathematics.

    Callers use ``strategy(task)``, which calls ``reduce`` and checks the
    answer (shapes, finiteness, ``l_c`` rows), raising
    :class:`~dynamics.errors.StrategyError` that names the strategy.
    ``handles_limits = False`` declares a strategy that leaves every limit to
    the actuator (the core then does not call it).  :meth:`kernel` names the
    compiled kernel that computes the same reduction, if there is one.

    Beyond the per-step contract, a strategy may declare (class attributes):

    - ``needs_preview = True``: the core computes the nominal linearization
      along the reference once per run (:class:`Preview`)
      and hands it over as ``task.preview``;
    - ``every_step = True``: the core calls it on every step, not only when
      ``u*`` leaves the box (it must return ``Reduction.keep_all`` to leave
      the step unchanged);
    - ``causal = False``: it uses the future of the run (the offline
      optimum); reports never rank it with the causal strategies;
    - state across the steps of one run, cleared by :meth:`reset`, which the
      core calls once before each run.

    Numbers a strategy puts into ``Reduction.info`` are summed and maximised
    over the run and stored as per-run metrics (``info.<key>_sum``/``_max``).
    """

    name = "base"
    parameters: dict = {}
    choices: dict = {}
    ranges: dict = {}
    handles_limits = True
    needs_preview = False
    every_step = False
    causal = True

    def __init__(self, **params):
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            raise ParameterError(
                unknown[0],
                f"strategy {self.name!r} has no parameter(s) {unknown}; expected some of {sorted(self.parameters)}",
            )
        for key, allowed in self.choices.items():
            if key in params and params[key] not in allowed:
                raise ParameterError(key, f"expected one of {list(allowed)}, got {params[key]!r}")
        for key, value in params.items():
            if key in self.ranges and range_mismatch(value, self.ranges[key]):
                raise ParameterError(key, f"expected {range_mismatch(value, self.ranges[key])}, got {value!r}")
            expected = kind_mismatch(self.parameters[key], value)
            if expected:
                default = self.parameters[key]
                raise ParameterError(key, f"expected {expected} (as the default {default!r}), got {value!r}")
        self.params = {**self.parameters, **params}

    def reset(self, run: RunContext) -> None:
        """Clear per-run state; called by the core once before each run (no-op by default)."""

    def start(self, run: RunContext) -> None:
        """Call :meth:`reset` for the run ``run``, as the core does: what it raises becomes a StrategyError.

        Raises
        ------
        StrategyError
            Naming the strategy, the exception and the line that raised it
            (``file:line``); :func:`reduction.simulate` lets it through, a
            study stores it as the run's status ``strategy_failed``.
        """
        try:
            self.reset(run)
        except Exception as exc:  # a plugin may raise anything
            raise StrategyError(raised(self.name, "reset()", exc)) from exc

    def reduce(self, task: ServoTask) -> Reduction:  # pragma: no cover - abstract
        raise NotImplementedError

    def kernel(self, l: int):
        """The compiled kernel that computes exactly this strategy's :meth:`reduce`, or None.

        The compiled closed loop runs a strategy only through the kernel it
        names here (:class:`~reduction.kernel_call.KernelCall`); None (the
        default, and what a built-in answers for a subclass or for a
        parameter its kernel does not honour) runs the Python loop under
        ``engine = "auto"`` and is refused under ``"compiled"``.

        Parameters
        ----------
        l : int
            Number of inputs (servo rows) of the run.

        Returns
        -------
        KernelCall or None
        """
        return None

    def __call__(self, task: ServoTask) -> Reduction:
        try:
            red = self.reduce(task)
        except Exception as exc:  # a plugin may raise anything
            raise StrategyError(raised(self.name, "", exc)) from exc
        return self._checked(red, task)

    def _checked(self, red, task):
        l = task.l
        where = f"strategy {self.name!r} at t={task.t:.6g} s"
        if not isinstance(red, Reduction):
            raise StrategyError(f"{where}: returned {type(red).__name__}, expected a Reduction")
        held, values, S = typed_arrays(red, where)
        if held.shape != (l,) or values.shape != (l,):
            raise StrategyError(f"{where}: held and values must have shape ({l},), got {held.shape} and {values.shape}")
        l_c = int((~held).sum())
        if S.shape != (l_c, l):
            raise StrategyError(f"{where}: S must have shape ({l_c}, {l}) for {l_c} free inputs, got {S.shape}")
        if not (np.all(np.isfinite(values[held])) and np.all(np.isfinite(S))):
            raise StrategyError(f"{where}: returned non-finite values")
        return Reduction(held, values, S, dict(red.info))

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"
