"""Study specs: TOML validated into frozen typed objects.

A spec has a ``[scenario]`` table (the base run) and optional ``[[cases]]``
(explicit runs, each overriding scenario fields; a ``label`` names it).
Errors name the field path, the bad value and what is expected.
"""

from __future__ import annotations

import copy
import itertools
import math
import re
import tomllib
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dynamics.errors import ParameterError, SpecError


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


class PlantSpec(_Frozen):
    substeps: int = Field(1, ge=1, description="RK4 substeps per controller step")
    mismatch: dict[str, float] = Field(default_factory=dict, description="plant system parameters")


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

    @field_validator("limits")
    @classmethod
    def _positive_limits(cls, v):
        vals = np.atleast_1d(np.asarray(v, dtype=float))
        if np.any(np.isnan(vals)) or np.any(vals <= 0):
            raise ValueError("expected positive limits in N m (inf for none)")
        return v

    @field_validator("trajectory")
    @classmethod
    def _has_kind(cls, v):
        if "kind" not in v or not isinstance(v["kind"], str):
            raise ValueError("expected a 'kind' (arctan, quintic or sinusoid)")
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


class StudySpec(_Frozen):
    name: str = Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$", description="results/<name>: a folder name")
    description: str = ""
    scenario: dict
    cases: list[dict] = Field(default_factory=list)
    axes: Axes = Axes()
    strategies: list[StrategyEntry] = Field(default_factory=list)
    plugins: list[str] = Field(default_factory=list)
    override_builtins: list[str] = Field(
        default_factory=list, description="built-in strategies a plugin of the same name may replace"
    )
    storage: StorageSpec = StorageSpec()
    report: ReportSpec = ReportSpec()
    bound: BoundSpec = BoundSpec()
    resources: ResourceSpec = ResourceSpec()
    repeat: int = Field(1, ge=1, le=1000, description="repetitions over measurement-noise seeds 0..repeat-1")
    engine: Literal["auto", "compiled", "python"] = Field(
        "auto", description="closed loop: compiled where it applies (auto), always compiled, or the Python reference"
    )


def _format_errors(exc: ValidationError, prefix=""):
    lines = []
    for err in exc.errors():
        path = ".".join(str(p) for p in (prefix, *err["loc"]) if p != "")
        value = err.get("input")
        shown = "" if isinstance(value, dict) else f" (got {value!r})"
        lines.append(f"{path}: {err['msg']}{shown}")
    return "; ".join(lines)


def deep_merge(base, override):
    """``base`` updated by ``override``, merging nested tables."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def resolve_scenario(data, where="scenario"):
    """Validate a scenario dict into a :class:`Scenario` (SpecError on bad input)."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format_errors(exc, where)) from None


def load_spec(path, overrides=()):
    """Read and validate a study spec.

    Parameters
    ----------
    path : path-like
    overrides : sequence of str
        ``PATH=VALUE`` items written into the spec before it is validated
        (:func:`studies.overrides.apply_overrides`).

    Returns
    -------
    spec : StudySpec
    scenarios : list of Scenario
        The resolved runs (one per case, or the scenario alone).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SpecError(f"{path}: no such spec file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    if overrides:
        from .overrides import apply_overrides

        data = apply_overrides(data, overrides)
    if isinstance(data.get("plugins"), list):  # relative to the spec's folder
        data["plugins"] = [str((path.parent / p).resolve()) for p in data["plugins"]]
    return parse_spec(data)


@contextmanager
def spec_field(prefix):
    """Re-raise a :class:`ParameterError` of the layers below as a :class:`SpecError` on ``prefix``.

    ``Measurement(kind="x")`` raises ``ParameterError("kind", ...)``; inside
    ``spec_field("measurement")`` it becomes ``SpecError("measurement.kind: ...")``.
    """
    try:
        yield
    except ParameterError as exc:
        raise SpecError(f"{prefix}.{exc.quantity}: {exc.detail}") from None


def check_strategies(scenarios, plugins=(), override=()):
    """Load ``plugins`` and check every run's strategy name and parameters.

    ``override`` names the built-ins a plugin may replace (``override_builtins``).
    Raises SpecError naming the run and the field.
    """
    from reduction.registry import get_strategy, load_plugin, unavailable

    for p in plugins:
        loaded = load_plugin(p, override)
        problem = unavailable().get(Path(p).name)
        if not loaded or (problem and ("name of a built-in" in problem or "must be dicts" in problem)):
            raise SpecError(f"plugins: {problem or p}")
    seen = set()
    for k, sc in enumerate(scenarios):
        key = (sc.strategy, repr(sorted(sc.strategy_params.items())))
        if key in seen:
            continue
        seen.add(key)
        try:
            with spec_field("strategy_params"):
                get_strategy(sc.strategy)(**sc.strategy_params)
        except SpecError as exc:
            raise SpecError(f"run {k} ({sc.label or sc.strategy}): {exc}") from None
        except KeyError as exc:
            raise SpecError(f"run {k}: strategy: {exc}") from None
        except Exception as exc:  # a plugin's constructor that raises: its fault, named, before anything runs
            raise SpecError(
                f"run {k} ({sc.label or sc.strategy}): strategy {sc.strategy!r} could not be made with "
                f"{dict(sc.strategy_params)}: {type(exc).__name__}: {exc}"
            ) from None


def _nested(path, value):
    """``"a.b"`` -> ``{"a": {"b": value}}``."""
    out = value
    for key in reversed(path.split(".")):
        out = {key: out}
    return out


def _grid(params):
    """Expand list-valued parameters into a list of dicts (their product)."""
    keys = list(params)
    values = [v if isinstance(v, list) else [v] for v in params.values()]
    return [dict(zip(keys, combo)) for combo in itertools.product(*values)]


def _check_run_count(spec):
    """Refuse, before expanding anything, a study of more runs than ``[resources] max_runs``."""
    count = max(1, len(spec.cases or ()))
    for values in spec.axes.product.values():
        count *= len(values) if isinstance(values, list) else 1
    if spec.axes.zip:
        count *= len(next(iter(spec.axes.zip.values())))
    strategies = [math.prod(len(v) if isinstance(v, list) else 1 for v in e.params.values()) for e in spec.strategies]
    count *= max(1, sum(strategies)) * spec.repeat
    if count > spec.resources.max_runs:
        raise SpecError(
            f"the study has {count:.3g} runs (cases x axes x strategies x repeat), more than resources.max_runs = "
            f"{spec.resources.max_runs}; narrow it, or raise [resources] max_runs if you mean it"
        )


def expand(spec):
    """All override dicts of a spec: cases x product axes x zip axes x strategies."""
    zipped = spec.axes.zip
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        raise SpecError(f"axes.zip: lists must have equal lengths, got { {k: len(v) for k, v in zipped.items()} }")
    for kind, axes in (("product", spec.axes.product), ("zip", zipped)):
        for name, values in axes.items():
            if name.split(".")[0] not in Scenario.model_fields:
                known = sorted(set(Scenario.model_fields) - {"label"})
                raise SpecError(f"axes.{kind}.{name}: no such scenario field; expected a path under one of {known}")
            if not values:
                raise SpecError(f"axes.{kind}.{name}: expected a non-empty list of values")
    _check_run_count(spec)
    zip_rows = [dict(zip(zipped, row)) for row in zip(*zipped.values())] if zipped else [{}]
    prod_rows = _grid(spec.axes.product) if spec.axes.product else [{}]
    strat_rows = [{"strategy": e.name, "strategy_params": p} for e in spec.strategies for p in _grid(e.params)] or [{}]
    for case, prod, zrow, strat in itertools.product(spec.cases or [{}], prod_rows, zip_rows, strat_rows):
        override = copy.deepcopy(case)
        for path, value in {**prod, **zrow}.items():
            override = deep_merge(override, _nested(path, value))
        yield deep_merge(override, strat)


def repetitions(scenarios, repeat):
    """Each scenario with random measurement repeated over the seeds 0..repeat-1.

    A run without noise or quantization is deterministic: it is kept once
    (its repetitions would be identical), with the seed it has.
    """
    if repeat == 1:
        return scenarios
    out = []
    for sc in scenarios:
        m = sc.measurement
        if m.noise == 0 and m.quantization == 0:
            out.append(sc)
        else:
            out += [sc.model_copy(update={"measurement": m.model_copy(update={"seed": k})}) for k in range(repeat)]
    return out


def from_manifest(data):
    """A spec as ``manifest.json`` stores it, with ``"inf"``, ``"-inf"``, ``"nan"`` read back as numbers.

    JSON has no infinity, so the manifest spells non-finite numbers as TOML
    does (``studies.study.jsonable``); the strict spec models want numbers.
    """
    if isinstance(data, dict):
        return {k: from_manifest(v) for k, v in data.items()}
    if isinstance(data, list):
        return [from_manifest(v) for v in data]
    if isinstance(data, str) and data in ("inf", "-inf", "nan"):
        return float(data)
    return data


def parse_spec(data):
    """Validate spec data (a dict as read from TOML); see :func:`load_spec`."""
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format_errors(exc)) from None
    resolve_scenario(spec.scenario)  # the base alone must be complete
    scenarios = [
        resolve_scenario(deep_merge(spec.scenario, override), f"run {k} ({override})")
        for k, override in enumerate(expand(spec))
    ]
    if spec.cases and not (spec.axes.product or spec.axes.zip or spec.strategies):
        labels = [s.label for s in scenarios if s.label]
        if len(set(labels)) != len(labels):
            raise SpecError(f"cases: labels must be unique, got {labels}")
    return spec, repetitions(scenarios, spec.repeat)
