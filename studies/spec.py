"""Study specs: TOML validated into frozen typed objects.

A spec has a ``[scenario]`` table (the base run) and optional ``[[cases]]``
(explicit runs, each overriding scenario fields; a ``label`` names it).
Errors name the field path, the bad value and what is expected.
"""

from __future__ import annotations

import copy
import itertools
import math
import tomllib
from contextlib import contextmanager
from pathlib import Path

from pydantic import ValidationError

from dynamics.errors import ParameterError, SpecError

from .spec_fields import (  # noqa: F401  (re-exported: the spec's models are imported from here)
    REPORT_SIGNALS,
    Axes,
    BoundSpec,
    ClusterSpec,
    Gains,
    InitialState,
    MeasurementSpec,
    PlantSpec,
    ReportSpec,
    ResourceSpec,
    Scenario,
    StorageSpec,
    StrategyEntry,
    StudySpec,
    _Frozen,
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

    A run without noise (on coordinates or on encoder angles) or
    quantization is deterministic: it is kept once (its repetitions would be
    identical), with the seed it has.
    """
    if repeat == 1:
        return scenarios
    out = []
    for sc in scenarios:
        m = sc.measurement
        if m.noise == 0 and m.quantization == 0 and m.encoder_noise == 0:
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
