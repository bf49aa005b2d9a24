"""One value for a run's setup: everything that defines a closed-loop run but the strategy.

:class:`RunSetup` is built once (by the study runner from a scenario, by
test helpers from a bundled study) and handed whole to
:func:`reduction.simulate`, :func:`reduction.offline.offline_optimum`,
:func:`reduction.loop.preview.nominal_preview` and the compiled engine
(:func:`reduction.loop.engine.run_compiled`).  A new field of the loop is
one field here plus its use.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from dynamics import ConstrainedModel, Friction, LinearServo, Measurement, actuator_bounds
from dynamics.actuator import Actuator
from dynamics.errors import ParameterError


def _frozen(a, name, shape):
    """A read-only float copy of ``a`` with ``shape`` (or a ParameterError naming ``name``)."""
    out = np.array(a, dtype=float, copy=True)
    if out.shape != shape:
        raise ParameterError(name, f"expected shape {shape}, got {out.shape}")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class RunSetup:
    """A closed-loop run's setup (SEED_CASES.md, "Loop"), frozen; the strategy is not part of it.

    Parameters
    ----------
    model : ConstrainedModel
        The controller's model (and the plant's, unless ``plant_model``).
    servo : LinearServo
        Servo constraints ``phi_s(q, t)`` (l rows).
    q0 : array (n,)
        Initial positions (m); projected onto the constraints before a run.
    y0 : array (n,) or None
        Initial velocities (m/s); None for rest.
    h : float
        Controller time step (s).
    duration : float
        Simulated time (s); the run has ``round(duration / h)`` steps.
    P, D : float
        Gains of eq. 7 (1/s^2, 1/s).
    limits : float, array (l,)
        Actuator limits ``|u_j| <= limits_j`` (N m); ``inf`` for none.
    weights : array (l,) or None
        Servo row weights ``w_j`` (ones if None).
    priority : sequence of int or None
        Servo rows, most important first (``0..l-1`` if None).
    measurement : str or Measurement
        What the controller reads (a kind of :class:`~dynamics.plant.Measurement`,
        or one with its noise, quantization and seed); it is reset before
        each run (:meth:`new_measurement`), so one setup gives the same run
        every time.
    actuator : Actuator or None
        Delay, lag and rate limit between command and plant
        (:mod:`dynamics.actuator`); None: the ideal clipping torque source.
    plant_model : ConstrainedModel or None
        The true system, for model-mismatch studies.
    plant_substeps : int
        RK4 substeps of the plant per controller step.
    check_path : bool
        Refuse, before running, a path outside the workspace
        (:class:`~dynamics.errors.WorkspaceError`).
    friction : Friction or None
        Viscous and Coulomb friction in the plant's actuated joints
        (:mod:`dynamics.friction`); with ``friction.compensated`` the
        controller's CTC step models it too (:attr:`controller_friction`).

    Attributes
    ----------
    lower, upper : ndarray (l,)
        The torque box (N m), read-only.
    n_steps : int
        Controller steps of the run.
    """

    model: ConstrainedModel
    servo: LinearServo
    q0: ArrayLike
    y0: ArrayLike | None = None
    h: float = 0.002
    duration: float = 10.0
    P: float = 25.0
    D: float = 10.0
    limits: float | ArrayLike = np.inf
    weights: ArrayLike | None = None
    priority: Sequence[int] | None = None
    measurement: str | Measurement = "backward_difference"
    actuator: Actuator | None = None
    plant_model: ConstrainedModel | None = None
    plant_substeps: int = 1
    check_path: bool = True
    friction: Friction | None = None
    lower: np.ndarray = field(init=False, repr=False)
    upper: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        n, l = self.model.n, self.model.l
        put = object.__setattr__
        put(self, "q0", _frozen(self.q0, "q0", (n,)))
        put(self, "y0", None if self.y0 is None else _frozen(self.y0, "y0", (n,)))
        for name in ("h", "duration", "P", "D"):
            value = getattr(self, name)
            if not (isinstance(value, int | float | np.number) and np.isfinite(value)):
                raise ParameterError(name, f"expected a finite number, got {value!r}")
            put(self, name, float(value))
        if self.h <= 0 or self.duration < 0:
            raise ParameterError("h", f"expected h > 0 and duration >= 0 (s), got {self.h!r}, {self.duration!r}")
        lower, upper = actuator_bounds(self.limits, l)
        put(self, "lower", _frozen(lower, "limits", (l,)))
        put(self, "upper", _frozen(upper, "limits", (l,)))
        weights = _frozen(np.ones(l) if self.weights is None else self.weights, "weights", (l,))
        if not np.all(np.isfinite(weights)):
            raise ParameterError("weights", f"expected finite numbers, got {weights}")
        put(self, "weights", weights)
        priority = tuple(range(l)) if self.priority is None else tuple(int(p) for p in self.priority)
        if len(set(priority)) != len(priority) or not all(0 <= p < l for p in priority):
            raise ParameterError("priority", f"expected distinct servo rows 0..{l - 1}, got {priority}")
        put(self, "priority", priority)
        if isinstance(self.measurement, str):
            put(self, "measurement", Measurement(self.measurement))
        if hasattr(self.measurement, "check"):
            self.measurement.check(self.h)  # what needs the step (an estimator's cutoff below Nyquist)
        if self.actuator is not None:
            if not isinstance(self.actuator, Actuator):
                raise ParameterError("actuator", f"expected an Actuator or None, got {type(self.actuator).__name__}")
            self.actuator.check(l, self.h)
        if not (isinstance(self.plant_substeps, int | np.integer) and self.plant_substeps >= 1):
            raise ParameterError("plant_substeps", f"expected an integer >= 1, got {self.plant_substeps!r}")
        if self.friction is not None:
            if not isinstance(self.friction, Friction):
                raise ParameterError("friction", f"expected a dynamics.Friction or None, got {self.friction!r}")
            try:
                self.friction.check(self.plant, self.q0, self.h / self.plant_substeps)
            except ParameterError as exc:
                raise ParameterError(f"friction.{exc.quantity}", exc.detail) from None

    @property
    def controller_friction(self) -> Friction | None:
        """The friction the controller's CTC step models: :attr:`friction` if compensated, else None."""
        return self.friction if self.friction is not None and self.friction.compensated else None

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.h))

    @property
    def plant(self) -> ConstrainedModel:
        """The true system: ``plant_model``, or ``model`` without mismatch."""
        return self.plant_model or self.model

    @property
    def known_rates(self) -> np.ndarray | None:
        """The actuators' rate limit (l,) (N m/s) the controller knows, or None."""
        return None if self.actuator is None else self.actuator.known_rates(self.model.l)

    def new_measurement(self) -> Measurement:
        """:attr:`measurement`, reset for a run (its noise generator at its seed, no past reading)."""
        self.measurement.reset()
        return self.measurement

    def replace(self, **changes) -> RunSetup:
        """This setup with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)
