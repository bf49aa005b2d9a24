"""Everything ``run`` would refuse, refused before anything runs (``validate`` and ``run`` alike).

:func:`parse_spec` checks each field on its own (types strict, names
known); :func:`check_runs` checks what depends on the resolved system: it
builds every distinct run's model, path, initial state and strategy exactly
as a worker would (:func:`studies.runner.build`, which checks the lengths
against the system with :func:`studies.runner.check_lengths`: ``limits``
per input, ``weights`` and ``priority`` per servo row, ``q``/``y`` per
coordinate; a given ``q`` on the constraints with
:func:`studies.initial_state.check_initial_q`; the reference path inside
the workspace for the whole run; a strategy's per-row
parameters with its ``check_rows``), that every number that must be finite
is, ``[report] weights`` per servo row, ``override_builtins`` naming
built-ins, the resource bounds of ``[resources]``, the stored signal names
and the ``[report]`` names.  Each error is a :class:`SpecError` naming the
run, the field path, the value and what is expected.
"""

from __future__ import annotations

import json
import math
import re

from dynamics.errors import ServoreduceError, SpecError, WorkspaceError

#: Prefixes of the stored signals (``[storage] signals``).
SIGNALS = ("s", "u", "u_cmd", "held", "servo_cost", "q", "y", "newton_iterations")
#: Fields whose numbers may be infinite (``limits = inf``: no limit).
MAY_BE_INFINITE = ("limits", "actuator.rate_limit")
#: The fields of a scenario its build does not check (runs differing only in them are built once).
_NOT_BUILT = {"label": True, "strategy": True, "strategy_params": True, "measurement": {"seed"}}


def check_runs(spec, scenarios, every=None):
    """Check every run of a study against its resolved system; raise :class:`SpecError` at the first problem.

    Parameters
    ----------
    spec : StudySpec
    scenarios : list of Scenario
        The runs (after repetitions and filters).
    every : list of Scenario or None
        The spec's runs before filters (what ``[report]`` names are checked
        against); ``scenarios`` if None.
    """
    from .runner import build, run_ids

    _check_signals(spec.storage.signals)
    _check_override(spec.override_builtins)
    seen = {}
    for k, sc in enumerate(scenarios):
        # what a build checks: not the strategy, nor the noise seed (a repetition builds as its first seed)
        key = json.dumps(sc.model_dump(mode="json", exclude=_NOT_BUILT), sort_keys=True)
        where = f"run {k} ({sc.label + ': ' if sc.label else ''}{sc.strategy})"
        try:
            _check_finite(sc.model_dump(exclude={"strategy", "strategy_params", "label"}))
            _check_size(sc, spec)
            if key not in seen:
                seen[key] = build(sc).setup  # its lengths checked by check_lengths
                _check_path(seen[key])
                _check_report_weights(spec.report.weights, seen[key])
            if spec.engine == "compiled":
                _check_compiled(sc, seen[key])
        except SpecError as exc:
            raise SpecError(f"{where}: {exc}") from None
        except ServoreduceError as exc:  # raised by the layers below for a value they cannot use
            raise SpecError(f"{where}: {exc}") from None
    every = scenarios if every is None else every
    _check_report(spec, every, run_ids(every, spec.engine))


def _check_path(setup):
    """The reference path within the workspace for the whole run, as :func:`reduction.simulate` checks it first.

    Raises
    ------
    SpecError
        On ``trajectory``, with the time and point where the path leaves the
        reachable workspace (or meets a singular configuration).
    """
    if not setup.check_path:
        return
    try:
        setup.servo.check(setup.model, 0.0, setup.n_steps * setup.h)
    except WorkspaceError as exc:
        raise SpecError(f"trajectory: {exc}; move or shrink the path, or shorten the run") from None


def _check_override(names):
    """``override_builtins``: each the name of a built-in strategy or estimator (a plugin may replace it)."""
    from dynamics.estimators import ESTIMATORS
    from reduction.registry import BUILTIN_NAMES

    builtins = BUILTIN_NAMES | set(ESTIMATORS)
    for name in names:
        if name not in builtins:
            raise SpecError(
                f"override_builtins: {name!r} names no built-in strategy or estimator; the built-ins are "
                f"{sorted(builtins)}"
            )


def _check_compiled(sc, setup):
    """``engine = "compiled"``: every run must have kernels (:func:`reduction.loop.engine.choose`)."""
    from reduction.loop.choice import choose
    from reduction.registry import get_strategy

    choose("compiled", setup, get_strategy(sc.strategy)(**sc.strategy_params))


def _check_finite(data, path=""):
    """Every number of ``data`` (a nested dict of a scenario) finite, but in :data:`MAY_BE_INFINITE`."""
    if isinstance(data, dict):
        for k, v in data.items():
            _check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(data, (list, tuple)):
        for i, v in enumerate(data):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(data, float) and not math.isfinite(data):
        field = path.split("[")[0]
        if not (field in MAY_BE_INFINITE and data > 0):
            raise SpecError(f"{path}: expected a finite number, got {data}")


def _check_size(sc, spec):
    """The run's step count and stored values within ``[resources]``."""
    steps = sc.duration / sc.h
    res = spec.resources
    if steps > res.max_steps:
        raise SpecError(
            f"duration / h: {sc.duration:g} s / {sc.h:g} s = {steps:.3g} steps, more than resources.max_steps = "
            f"{res.max_steps}; shorten the run, coarsen h, or raise [resources] max_steps if you mean it"
        )
    stored = steps / spec.storage.every * 12  # about a dozen signals per sample of a two-link arm
    if stored > res.max_stored:
        raise SpecError(
            f"storage: about {stored:.3g} stored values per run ({steps:.3g} steps / every {spec.storage.every}), "
            f"more than resources.max_stored = {res.max_stored}; raise [storage] every, keep fewer signals, "
            "or raise [resources] max_stored if you mean it"
        )


def _check_signals(signals):
    """Each ``[storage] signals`` item a prefix of a stored signal (``s``, ``u1``, ``held``, ``q3``, ``servo_cost``)."""
    for s in signals or ():
        if s == "all":  # every signal
            continue
        if not (any(p.startswith(s) for p in SIGNALS if s) or re.fullmatch(r"(s|u|held|q|y)\d+(_cmd)?", s)):
            raise SpecError(f"storage.signals: unknown signal {s!r}; expected prefixes of {list(SIGNALS)}")


def _check_report_weights(weights, setup):
    """``[report] weights``: one per servo row of the run's system (what the ``weighted`` score multiplies)."""
    l = setup.servo.G.shape[0]
    if weights is not None and len(weights) != l:
        raise SpecError(
            f"report.weights: expected {l} weights (one per servo row of {setup.model.name}), got {len(weights)}: "
            f"{list(weights)}"
        )


def _check_report(spec, scenarios, ids):
    """``[report] show``, ``reference``, ``baseline`` and ``verdict_by`` name runs or parameters the study has."""
    labels = {sc.label for sc in scenarios if sc.label}
    strategies = {sc.strategy for sc in scenarios}
    known = labels | set(ids) | {i[:8] for i in ids}
    for s in spec.report.show:
        if s not in known:
            raise SpecError(f"report.show: {s!r} names no run; expected a case label ({sorted(labels)}) or a run id")
    for s in spec.report.reference:
        if s not in labels and s.split(":")[0] not in labels and s.split("[")[0] not in strategies:
            raise SpecError(f"report.reference: {s!r} names no case or variant; expected one of {sorted(labels)}")
    b = spec.report.baseline
    if b is not None and b.split(": ")[-1].split("[")[0] not in strategies:
        raise SpecError(f"report.baseline: {b!r} names no variant of this study (strategies {sorted(strategies)})")
    by = spec.report.verdict_by
    if by is not None:
        from .runner import flat_parameters

        columns = set().union(*(flat_parameters(sc) for sc in scenarios))
        if by not in columns:
            raise SpecError(f"report.verdict_by: {by!r} is no run parameter; expected one of {sorted(columns)}")
