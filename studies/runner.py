"""From a resolved :class:`~studies.spec.Scenario` to a stored run."""

from __future__ import annotations

import hashlib
import json
import time
import traceback
from typing import NamedTuple

import numpy as np

from dynamics import Measurement, make_path
from dynamics.errors import ServoreduceError, SpecError, StrategyError
from dynamics.estimators import get_estimator
from dynamics.systems import assemble, get_system
from reduction import ReductionStrategy, RunSetup, simulate
from reduction.loop.preview import nominal_preview
from reduction.registry import get_strategy, load_plugin, strategy_identity

from .initial_state import check_initial_q
from .limits import RunTimeout, interrupted, time_limit
from .loop_parts import actuator_of, friction_of, measurement_of
from .metrics import run_metrics, servo_path_metrics
from .spec import StorageSpec, spec_field

#: Measurement fields left out of a run's parameters while unset, so runs without sensors keep their ids.
SENSOR_FIELDS = ("encoder_bits", "encoder_resolution", "encoder_noise", "estimator", "estimator_params")


def scenario_params(scenario):
    """The resolved parameters of a run as a JSON-able dict (label excluded)."""
    params = scenario.model_dump(mode="json")
    params.pop("label")
    meas = params["measurement"]
    for key in SENSOR_FIELDS:
        if meas[key] in (None, {}, 0.0):
            del meas[key]
    if params["actuator"] is None:  # runs without actuator dynamics keep their ids
        del params["actuator"]
    if params["plant"]["friction"] is None:  # runs without friction keep their ids
        del params["plant"]["friction"]
    return params


def strategy_defaults(name):
    """Default parameters of a built-in or installed strategy, as ``manifest.json`` records them.

    None for a strategy loaded from a loose plugin file: the report then
    names every parameter its runs set (as it always has for plugins).

    Raises
    ------
    ServoreduceError
        If no strategy ``name`` is available.
    """
    cls = get_strategy(name)
    return None if getattr(cls, "source_digest", None) else dict(cls.parameters)


def run_name(scenario, rid=None):
    """What a message calls a run: ``C: qp[backend=osqp] limits=0.03 (1a2b3c4d)``."""
    params = ",".join(f"{k}={v}" for k, v in sorted(scenario.strategy_params.items()))
    name = f"{scenario.strategy}[{params}]" if params else scenario.strategy
    head = f"{scenario.label}: {name}" if scenario.label else name
    limits = scenario.limits if not isinstance(scenario.limits, list) else "/".join(map(str, scenario.limits))
    return f"{head} limits={limits}" + (f" ({rid[:8]})" if rid else "")


def run_id(scenario, engine="auto"):
    """Deterministic id: hash of the resolved parameters, the strategy's identity and the kernels that run.

    Parameters
    ----------
    scenario : Scenario
    engine : {"auto", "compiled", "python"}
        The study's engine; the id covers the digest of the kernel sources
        of the engine the run takes (:func:`run_kernels`), so editing a
        kernel changes the ids of exactly the runs that ran it.

    Returns
    -------
    str
        16 hex digits.
    """
    return run_ids([scenario], engine)[0]


def run_ids(scenarios, engine="auto"):
    """:func:`run_id` of each scenario, the sources of each strategy, estimator and engine hashed once.

    Parameters
    ----------
    scenarios : sequence of Scenario
    engine : {"auto", "compiled", "python"}

    Returns
    -------
    list of str
    """
    identity, kernels = {}, {}

    def identity_of(kind, name, get):
        if (kind, name) not in identity:
            try:
                cls = get(name)
                identity[kind, name] = strategy_identity(cls), cls
            except ServoreduceError:
                identity[kind, name] = name, None
        return identity[kind, name]

    out = []
    for sc in scenarios:
        payload = scenario_params(sc)
        payload["strategy_identity"], cls = identity_of("strategy", sc.strategy, get_strategy)
        if cls is not None:
            payload["strategy_params"] = {**cls.parameters, **sc.strategy_params}  # defaults spelled out or not
        if sc.measurement.estimator is not None:  # a plugin estimator's source is part of its runs' identity
            payload["estimator_identity"] = identity_of("estimator", sc.measurement.estimator, get_estimator)[0]
        chosen = run_engine(sc, engine)
        if chosen not in kernels:
            kernels[chosen] = run_kernels(sc, engine, chosen)
        payload["kernels"] = kernels[chosen]
        text = json.dumps(payload, sort_keys=True, allow_nan=True)
        out.append(hashlib.sha256(text.encode()).hexdigest()[:16])
    return out


#: The parts of a run the engine choice reads, by (system, system_params, trajectory, sensors' estimator or
#: False: the estimator's type decides whether it has a kernel).
_LOOP_PARTS = {}


def run_engine(scenario, engine="auto"):
    """The closed loop a scenario's run takes, ``"compiled"`` or ``"python"``, decided without numba.

    None where it cannot be decided: the scenario does not build, or
    ``engine = "compiled"`` has no kernel for it (the run is then invalid).
    """
    from reduction.loop.choice import LoopParts, choose

    sensors = scenario.measurement.uses_sensors and (scenario.measurement.estimator or "backward_difference")
    key = json.dumps([scenario.system, scenario.system_params, scenario.trajectory, sensors], sort_keys=True)
    try:
        if key not in _LOOP_PARTS:
            system = get_system(scenario.system)
            model = system.build(**scenario.system_params)
            traj = dict(scenario.trajectory)
            servo = system.servo(model, make_path(traj.pop("kind"), **traj))
            meas = measurement_of(scenario.measurement, model) if sensors else Measurement()  # its type is what counts
            _LOOP_PARTS[key] = LoopParts(model, model, servo, meas)  # the plant: the model's class
        parts = _LOOP_PARTS[key]._replace(actuator=actuator_of(scenario))
        cls = get_strategy(scenario.strategy)
        if cls.kernel is ReductionStrategy.kernel:  # names no kernel: no instance needed to know
            return choose(engine, parts, _NoKernel())
        return choose(engine, parts, cls(**scenario.strategy_params))
    except ServoreduceError:
        return None


class _NoKernel(ReductionStrategy):
    """Stands for a strategy that names no kernel (not built: its constructor may import a library)."""

    name = "without a kernel"


def run_kernels(scenario, engine="auto", chosen=False):
    """``{"engine", "digest"}`` of the kernels a scenario's run executes (:func:`reduction.loop.choice.kernel_digest`).

    Recorded in ``runs.parquet`` as column ``kernels`` (the digest) and in the run id.  ``chosen``: the
    engine :func:`run_engine` chose, if known.
    """
    from reduction.loop.choice import kernel_digest

    chosen = run_engine(scenario, engine) if chosen is False else chosen
    return {"engine": chosen, "digest": None if chosen is None else kernel_digest(chosen)}


def check_lengths(sc, model, servo):
    """``limits``, ``weights`` and ``priority`` of scenario ``sc`` against the resolved model and servo."""
    n_u, l = len(model.input_names), servo.G.shape[0]
    limits = np.atleast_1d(np.asarray(sc.limits, dtype=float))
    if limits.size not in (1, n_u):
        raise SpecError(f"limits: expected one number or {n_u} (one per input of {model.name}), got {limits.size}")
    if sc.weights is not None:
        w = np.asarray(sc.weights, dtype=float)
        if w.shape != (l,) or not (w > 0).all():
            raise SpecError(f"weights: expected {l} positive numbers (one per servo row), got {sc.weights}")
    if sc.priority is not None:
        p = list(sc.priority)
        if len(set(p)) != len(p) or not all(0 <= i < l for i in p):
            raise SpecError(f"priority: expected distinct servo rows 0..{l - 1} (0-based), got {p}")


class BuiltRun(NamedTuple):
    """A scenario built: ``simulate(*build(scenario))`` runs it."""

    setup: RunSetup
    strategy: ReductionStrategy


def build(scenario):
    """The run of a scenario: its :class:`~reduction.loop.setup.RunSetup` and strategy.

    A strategy with a ``check_rows(l)`` method (:class:`reduction.lex.Lexicographic`)
    has its per-row parameters checked against the ``l`` servo rows here.

    Returns
    -------
    BuiltRun
        ``(setup, strategy)``; a value the layers below refuse raises
        :class:`~dynamics.errors.SpecError` naming the spec's field.
    """
    system = get_system(scenario.system)
    with spec_field("system_params"):
        model = system.build(**scenario.system_params)
    with spec_field("plant.mismatch"):
        plant_model = (
            system.build(**{**scenario.system_params, **scenario.plant.mismatch}) if scenario.plant.mismatch else None
        )
    traj = dict(scenario.trajectory)
    with spec_field("trajectory"):
        servo = system.servo(model, make_path(traj.pop("kind"), **traj))
    init = scenario.initial_state
    if init.q is not None:
        q0 = np.asarray(init.q, dtype=float)
    else:
        with spec_field("initial_state"):
            q0 = assemble(model, servo, system.guess, init.offset)
    y0 = None if init.y is None else np.asarray(init.y, dtype=float)
    for name, arr in (("q", q0), ("y", y0)):
        if arr is not None and arr.shape != (model.n,):
            raise SpecError(f"initial_state.{name}: expected {model.n} numbers for {model.name}, got {arr.size}")
    if init.q is not None:
        check_initial_q(model, q0)
    with spec_field("measurement"):
        measurement = measurement_of(scenario.measurement, model)
        if hasattr(measurement, "check"):
            measurement.check(scenario.h)
    friction = friction_of(scenario.plant, plant_model or model, q0, scenario.h)
    with spec_field("strategy_params"):
        strategy = get_strategy(scenario.strategy)(**scenario.strategy_params)
    check_lengths(scenario, model, servo)
    if hasattr(strategy, "check_rows"):  # per-row parameters (lex levels) need the system's servo rows
        with spec_field("strategy_params"):
            strategy.check_rows(servo.G.shape[0])
    setup = RunSetup(
        model,
        servo,
        q0,
        y0,
        h=scenario.h,
        duration=scenario.duration,
        P=scenario.gains.P,
        D=scenario.gains.D,
        limits=scenario.limits,
        weights=scenario.weights,
        priority=scenario.priority,
        measurement=measurement,
        actuator=actuator_of(scenario, model.l),
        plant_model=plant_model,
        plant_substeps=scenario.plant.substeps,
        friction=friction,
    )
    return BuiltRun(setup, strategy)


#: Previews computed in this process, by what they depend on (see :func:`cached_preview`).
_PREVIEWS = {}


def cached_preview(scenario, setup):
    """The nominal linearization of a run, computed once per (system, trajectory, h, gains, start).

    Strategies that need the preview share it across the runs of a study
    (within a worker process); it does not depend on limits or strategy.
    """
    key = json.dumps(
        [
            scenario.system,
            scenario.system_params,
            scenario.trajectory,
            scenario.h,
            scenario.duration,
            scenario.gains.model_dump(),
            scenario.initial_state.model_dump(),
        ],
        sort_keys=True,
    )
    if key not in _PREVIEWS:
        _PREVIEWS[key] = nominal_preview(setup)
    return _PREVIEWS[key]


def flat_parameters(scenario):
    """Run parameters as flat columns for ``runs.parquet``."""
    p = scenario_params(scenario)
    flat = {"label": scenario.label}
    for key, value in p.items():
        if isinstance(value, dict):
            for k, v in value.items():
                flat[f"{key}.{k}"] = json.dumps(v) if isinstance(v, (list, dict)) else v
        elif isinstance(value, list):
            flat[key] = json.dumps(value)
        else:
            flat[key] = value
    return flat


def execute(scenario, storage=None, plugins=(), timeout=None, override=(), engine="auto"):
    """Run one scenario; never raises for a failing run.

    ``storage`` (:class:`~studies.spec.StorageSpec`) selects and decimates
    the stored signals; ``plugins`` are loose strategy files to load first
    (a worker process starts without them; ``override``: the built-ins
    they may replace); ``timeout`` (s) ends the run as
    status ``timeout`` (:func:`studies.limits.time_limit`); ``engine``: the
    closed loop (:mod:`reduction.loop.choice`), recorded as column ``engine``
    with the digest of the kernel sources that ran as column ``kernels``
    (both part of the run id: :func:`run_id`).  A plugin's
    ``sys.exit`` or ``KeyboardInterrupt`` is its run's ``error``, not the
    sweep's end (unless this process was interrupted: see
    :func:`studies.limits.interrupted`).

    Returns
    -------
    record : dict
        One row of ``runs.parquet``: id, parameters, status, message,
        metrics, timings.
    timeseries : pandas.DataFrame
        The stored signals, wide: column ``t``, then one column per signal
        (:func:`wide_timeseries`; only ``t`` and no row if nothing ran).
    """
    wall0 = time.perf_counter()
    for p in plugins:
        load_plugin(p, override)
    rid = run_id(scenario, engine)
    record = {"run_id": rid, **flat_parameters(scenario), "kernels": run_kernels(scenario, engine)["digest"]}
    try:
        with time_limit(timeout):
            setup, strategy = build(scenario)
            preview = cached_preview(scenario, setup) if strategy.needs_preview else None
            res = simulate(setup, strategy, preview=preview, engine=engine)
    except StrategyError as exc:  # its reset() raised: the run's status, as a failure of reduce() is
        return _failed(record, "strategy_failed", str(exc), wall0)
    except ServoreduceError as exc:
        return _failed(record, "invalid", str(exc), wall0)
    except RunTimeout:
        msg = f"the run went past its time limit of {timeout:g} s (resources.timeout, --timeout)"
        return _failed(record, "timeout", msg, wall0)
    except (KeyboardInterrupt, SystemExit) as exc:
        if isinstance(exc, KeyboardInterrupt) and interrupted():
            raise  # the user's Ctrl-C: the sweep stops
        msg = f"{type(exc).__name__}({exc}) raised inside the run (a plugin?)\n{traceback.format_exc(limit=3)}"
        return _failed(record, "error", msg, wall0)
    except Exception as exc:  # a bug or a plugin's failure must not stop the sweep
        return _failed(record, "error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}", wall0)
    record.update(status=res.status, message=res.message, engine=res.engine)
    record.update(run_metrics(res, weights=scenario.weights))
    record.update(servo_path_metrics(res, setup.servo))
    record.update(
        wall_time=time.perf_counter() - wall0,
        controller_time=res.controller_time,
        plant_time=res.plant_time,
    )
    return record, wide_timeseries(res, storage)


def _failed(record, status, message, wall0):
    record.update(status=status, message=message, wall_time=time.perf_counter() - wall0)
    return record, empty_timeseries()


def failed_run(scenario, status, message, engine="auto"):
    """The stored result of a run that could not report one itself (its worker died, it hung)."""
    record = {"run_id": run_id(scenario, engine), **flat_parameters(scenario), "status": status, "message": message}
    record["kernels"] = run_kernels(scenario, engine)["digest"]
    return {**record, "wall_time": float("nan")}, empty_timeseries()


def empty_timeseries():
    """The stored signals of a run that computed nothing: column ``t``, no row."""
    import pandas as pd  # here, not at the top: ``validate`` builds runs with this module and never stores one

    return pd.DataFrame({"t": pd.Series(dtype=float)})


def wide_timeseries(res, storage=None):
    """The stored signals of a result, wide: column ``t``, then the signals ``storage`` keeps, as float64.

    ``storage`` (:class:`~studies.spec.StorageSpec`, its defaults if None)
    picks the signals (:meth:`~studies.spec.StorageSpec.keeps`; by default
    what the report draws: s*, u*, held*) and keeps every ``every``-th sample.
    """
    storage = storage or StorageSpec()
    wide = res.to_frame()
    wide = wide[[c for c in wide.columns if storage.keeps(c)]].iloc[:: storage.every].astype(float)
    return wide.reset_index()
