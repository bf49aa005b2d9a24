"""The typed fields of a study spec: frozen pydantic models, strict types, each number's range.

:mod:`studies.spec` reads a TOML file into these (:class:`StudySpec`) and
re-exports them; the models name what each field means and its unit.
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)  # strict: no number given as a string


class Gains(_Frozen):
    """Servo-constraint gains of seed eq. 7."""

    P: float = Field(gt=0, description="position gain, 1/s^2")
    D: float = Field(ge=0, description="velocity gain, 1/s")


class MeasurementSpec(_Frozen):
    """What the controller reads: coordinates (``noise``, ``quantization``) or encoders, and an estimator.

    ``encoder_bits`` (per revolution) or ``encoder_resolution`` (rad), one
    number or one per measured joint, read the joint angles and reconstruct
    the coordinates (:class:`dynamics.sensors.Sensors`); ``estimator`` names a
    velocity estimator of :mod:`dynamics.estimators` with its
    ``estimator_params``.  Unset, the run is the plain coordinate measurement.
    """

    kind: Literal["backward_difference", "exact"] = "backward_difference"
    noise: float = Field(0.0, ge=0, description="position noise std, m")
    quantization: float = Field(0.0, ge=0, description="position quantization step, m")
    seed: int = 0
    encoder_bits: int | list[int] | None = Field(None, description="encoder resolution, bits per revolution")
    encoder_resolution: float | list[float] | None = Field(None, description="encoder quantum, rad")
    encoder_noise: float = Field(0.0, ge=0, description="angle noise std, rad")
    estimator: str | None = Field(None, description="velocity estimator (dynamics.estimators)")
    estimator_params: dict[str, float | int | str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _sensors(self):
        if self.encoder_bits is not None and self.encoder_resolution is not None:
            raise ValueError("expected one of 'encoder_bits' or 'encoder_resolution', not both")
        if self.kind == "exact" and (self.uses_sensors or self.encoder_noise):
            raise ValueError("kind = 'exact' reads the plant's velocity: no encoders or estimator with it")
        if self.estimator_params and self.estimator is None:
            raise ValueError("'estimator_params' without an 'estimator'")
        if self.encoder_noise and not self.has_encoders:
            raise ValueError("'encoder_noise' without encoders ('encoder_bits' or 'encoder_resolution')")
        if self.has_encoders and (self.noise or self.quantization):
            raise ValueError("'noise' and 'quantization' are on coordinates; with encoders use 'encoder_noise'")
        return self

    @property
    def has_encoders(self):
        return self.encoder_bits is not None or self.encoder_resolution is not None

    @property
    def uses_sensors(self):
        """Encoders or an estimator: the run reads through :class:`dynamics.sensors.Sensors`."""
        return self.has_encoders or self.estimator is not None


class InitialState(_Frozen):
    """Either ``q`` or ``offset`` (servo errors at t = 0, the system assembles q)."""

    q: list[float] | None = Field(None, description="descriptor coordinates, m")
    offset: list[float] | None = Field(None, description="servo errors at t = 0, m")
    y: list[float] | None = Field(None, description="velocities, m/s; rest if omitted")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.q is None) == (self.offset is None):
            raise ValueError("expected exactly one of 'q' (coordinates) or 'offset' (servo errors at t = 0)")
        return self


_Coefficient = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class FrictionSpec(_Frozen):
    """Viscous and smooth Coulomb friction in the actuated joints (:mod:`dynamics.friction`).

    ``viscous`` and ``coulomb``: one number for every joint or one per input.
    """

    viscous: _Coefficient | list[_Coefficient] = Field(0.0, description="viscous coefficient b, N m s/rad")
    coulomb: _Coefficient | list[_Coefficient] = Field(0.0, description="Coulomb torque F_c, N m")
    smoothing: float = Field(0.05, gt=0, allow_inf_nan=False, description="w_s of F_c tanh(w / w_s), rad/s")
    compensated: bool = Field(False, description="the controller's CTC step models the same friction")


class PlantSpec(_Frozen):
    substeps: int = Field(1, ge=1, description="RK4 substeps per controller step")
    mismatch: dict[str, float] = Field(default_factory=dict, description="plant system parameters")
    friction: FrictionSpec | None = Field(None, description="joint friction of the plant")


def _positive_or_inf(v, message):
    """``v`` (a number or a list) if every value is > 0 (``inf`` allowed), else ValueError(``message``)."""
    vals = np.atleast_1d(np.asarray(v, dtype=float))
    if np.any(np.isnan(vals)) or np.any(vals <= 0):
        raise ValueError(message)
    return v


class ActuatorSpec(_Frozen):
    """Actuator dynamics between command and plant (:mod:`dynamics.actuator`); unset: the ideal source."""

    delay_steps: int = Field(0, ge=0, le=1000, description="computation delay, controller steps")
    rate_limit: float | list[float] = Field(np.inf, description="torque rate limit per input, N m/s; inf for none")
    time_constant: float | list[float] = Field(0.0, description="first-order lag per input, s; 0 for none")
    known: bool = Field(True, description="the controller knows the rate limit (its strategies see the reachable box)")

    @field_validator("rate_limit")
    @classmethod
    def _positive_rates(cls, v):
        return _positive_or_inf(v, "expected rates > 0 in N m/s (inf for none)")

    @field_validator("time_constant")
    @classmethod
    def _finite_lags(cls, v):
        vals = np.atleast_1d(np.asarray(v, dtype=float))
        if not np.all(np.isfinite(vals)) or np.any(vals < 0):
            raise ValueError("expected finite time constants >= 0 in s (0 for none)")
        return v


class Scenario(_Frozen):
    """One fully resolved run configuration."""

    label: str = ""
    system: str = "two_link"
    system_params: dict[str, float] = Field(default_factory=dict)
    trajectory: dict[str, float | str | list[float]] = Field(default_factory=lambda: {"kind": "arctan"})
    limits: float | list[float] = Field(np.inf, description="|u_j| <= limits_j, N m; inf for none")
    gains: Gains = Gains(P=25.0, D=10.0)
    h: float = Field(0.002, gt=0, description="controller time step, s")
    duration: float = Field(10.0, gt=0, description="simulated time, s")
    measurement: MeasurementSpec = MeasurementSpec()
    initial_state: InitialState
    strategy: str = "none"
    strategy_params: dict[str, float | str | bool | list[float] | list[int]] = Field(default_factory=dict)
    weights: list[float] | None = None
    priority: list[int] | None = None
    plant: PlantSpec = PlantSpec()
    actuator: ActuatorSpec | None = None

    @field_validator("limits")
    @classmethod
    def _positive_limits(cls, v):
        return _positive_or_inf(v, "expected positive limits in N m (inf for none)")

    @field_validator("trajectory")
    @classmethod
    def _has_kind(cls, v):
        if "kind" not in v or not isinstance(v["kind"], str):
            raise ValueError("expected a 'kind' (arctan, quintic, sinusoid or pick_and_place)")
        for key, value in v.items():
            if key != "kind" and isinstance(value, str):
                raise ValueError(f"{key}: expected a number, got the string {value!r}")
        return v


class StrategyEntry(_Frozen):
    """A strategy of the sweep; list-valued ``params`` are a grid."""

    name: str
    params: dict[str, float | str | bool | list] = Field(default_factory=dict)


class Axes(_Frozen):
    """Swept scenario fields by dotted path (``"trajectory.speed"``).

    ``product`` axes combine as a Cartesian product; ``zip`` axes (equal
    lengths) vary together, as one more product axis.
    """

    product: dict[str, list] = Field(default_factory=dict)
    zip: dict[str, list] = Field(default_factory=dict)


#: The signals stored when ``[storage] signals`` is omitted: what the report draws (s1.., u1.., held1..).
REPORT_SIGNALS = re.compile(r"(s|u|held)\d+")


class StorageSpec(_Frozen):
    signals: list[str] | None = Field(
        None,
        description="time-series signal prefixes to store; if omitted, what the report draws (servo errors s1.., "
        'applied torques u1.., held flags held1..); ["all"]: every signal',
    )
    every: int = Field(1, ge=1, description="store every k-th sample")

    @field_validator("signals")
    @classmethod
    def _all_alone(cls, v):
        if v is not None and "all" in v and len(v) > 1:
            raise ValueError(f'"all" stores every signal and comes alone, got {v}')
        return v

    def keeps(self, name):
        """Whether the signal ``name`` is stored: it starts with one of ``signals``, or the default set has it."""
        if self.signals is None:
            return REPORT_SIGNALS.fullmatch(name) is not None
        return self.signals == ["all"] or any(name.startswith(p) for p in self.signals)


class ReportSpec(_Frozen):
    show: list[str] = Field(default_factory=list, description="labels or run ids of runs to plot")
    reference: list[str] = Field(
        default_factory=list, description="case labels or variants shown for reference, never ranked"
    )
    baseline: str | None = Field(None, description="the variant margins are stated against (default: none)")
    score: Literal["worst_rms", "priority", "mean_rms", "weighted"] = Field(
        "worst_rms", description="what ranks the comparison table (studies.report.score)"
    )
    weights: list[float] | None = Field(None, description="servo-row weights of score = 'weighted'")
    verdict_by: str | None = Field(
        None, description="a run parameter ('label', 'limits', 'measurement.encoder_bits', ...): a verdict per value"
    )

    @model_validator(mode="after")
    def _weights_for_weighted(self):
        if self.score == "weighted" and not self.weights:
            raise ValueError("score 'weighted' needs weights, one per servo row, e.g. weights = [1.0, 0.5]")
        if self.weights is not None and not all(np.isfinite(w) and w >= 0 for w in self.weights):
            raise ValueError(f"weights: expected finite numbers >= 0, got {self.weights}")
        return self


class ResourceSpec(_Frozen):
    """Bounds on one run, checked before anything runs; raise them explicitly for a run that needs more."""

    max_steps: int = Field(1_000_000, ge=1, description="controller steps of one run (duration / h)")
    max_stored: int = Field(20_000_000, ge=1, description="stored time-series values of one run")
    max_runs: int = Field(1_000_000, ge=1, description="runs of the study (counted before they are expanded)")
    timeout: float = Field(600.0, gt=0, allow_inf_nan=True, description="wall-clock seconds of one run; inf: none")


class BoundSpec(_Frozen):
    """The offline optimum per grid point (``servoreduce bound``), at the end of ``servoreduce run`` if enabled."""

    enabled: bool = False
    max_iter: int = Field(60, ge=0, description="most QPs per grid point")
    tol: float = Field(1e-4, ge=0, description="relative ISE improvement that ends the iteration")
    backend: Literal["riccati", "clarabel", "osqp"] = Field(
        "riccati",
        description="QP solver of the offline optimum: the compiled Riccati interior-point method, "
        "or the sparse references clarabel and osqp",
    )


class ClusterSpec(_Frozen):
    """The batch jobs of ``run --cluster slurm|pbs`` (dask-jobqueue): each job one Dask worker process.

    A field left out takes dask-jobqueue's own configuration
    (``~/.config/dask/jobqueue.yaml``, its ``slurm:`` or ``pbs:`` section),
    then its default.
    """

    cores: int | None = Field(None, ge=1, description="cores of one job (its worker runs one run per core)")
    memory: str | None = Field(None, pattern=r"^\d+(\.\d+)?\s*[KMGT]i?B$", description="memory of one job, e.g. '4GB'")
    walltime: str | None = Field(None, pattern=r"^(\d+-)?\d{1,3}(:\d\d){0,2}$", description="time limit of a job")
    queue: str | None = Field(None, description="queue (Slurm partition)")
    account: str | None = Field(None, description="account (project) charged")
    job_extra: list[str] = Field(default_factory=list, description="more scheduler directives, e.g. '--qos=long'")
    interface: str | None = Field(None, description="network interface the workers and scheduler talk on")


class StudySpec(_Frozen):
    name: str = Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$", description="results/<name>: a folder name")
    description: str = ""
    scenario: dict
    cases: list[dict] = Field(default_factory=list)
    axes: Axes = Axes()
    strategies: list[StrategyEntry] = Field(default_factory=list)
    plugins: list[str] = Field(default_factory=list)
    override_builtins: list[str] = Field(
        default_factory=list, description="built-in strategies or estimators a plugin of the same name may replace"
    )
    storage: StorageSpec = StorageSpec()
    report: ReportSpec = ReportSpec()
    bound: BoundSpec = BoundSpec()
    resources: ResourceSpec = ResourceSpec()
    cluster: ClusterSpec = ClusterSpec()
    repeat: int = Field(1, ge=1, le=1000, description="repetitions over measurement-noise seeds 0..repeat-1")
    engine: Literal["auto", "compiled", "python"] = Field(
        "auto", description="closed loop: compiled where it applies (auto), always compiled, or the Python reference"
    )
