"""The offline optimum of a study: one bound per grid point, every run's gap to it.

A *grid point* is a set of runs that differ only in the strategy (name and
parameters): same system, trajectory, limits, gains, h, measurement, weights,
priority, plant.  For each, the causal strategy run with the lowest ISE
(``h sum_{k>=1} sum_j w_j s_j^2``, the stored ``ise`` metric or, for a study
stored without it, from re-simulating the run) is re-simulated at full
resolution and its applied torques start :func:`reduction.offline.offline_optimum`.

``bound.parquet`` (in the results folder, written atomically) has one row per
grid point: the grid parameters (the runs' parameter columns without the
strategy ones), ``grid_key``, ``ise_bound``, ``start_strategy``,
``start_run_id``, ``ise_start``, ``iterations``, ``status``, ``message``,
``wall_time`` and ``run_ise`` (JSON ``{run_id: ise}`` of the grid point's runs,
as compared).  :func:`gap_table` adds each run's ``bound_ise`` and
``gap = ise / bound_ise`` (>= 1 for every causal run, up to round-off: the
bound starts from the best of them and never gets worse).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import traceback
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from dynamics.errors import SpecError
from reduction import simulate
from reduction.offline import integrated_squared_error, offline_optimum
from reduction.registry import get_strategy, load_plugin

from .executors import SerialExecutor
from .runner import build, cached_preview, flat_parameters, run_id, scenario_params
from .spec import Scenario, from_manifest, parse_spec
from .storage import MANIFEST, RUNS, _atomic_parquet, read_manifest, read_runs

logger = logging.getLogger(__name__)

#: The parameter fields of a run (flat columns start with one of them), as :func:`_params_key` compares them.
PARAMETER_KEYS = frozenset(Scenario.model_fields) - {"label"}

BOUND = "bound.parquet"
#: Scenario fields that tell the runs of one grid point apart.
STRATEGY_FIELDS = ("strategy", "strategy_params")


def grid_key(scenario):
    """Hash of a scenario's parameters without the strategy ones."""
    params = scenario_params(scenario)
    for key in STRATEGY_FIELDS:
        params.pop(key)
    return hashlib.sha256(json.dumps(params, sort_keys=True, allow_nan=True).encode()).hexdigest()[:16]


def grid_parameters(scenario):
    """The flat parameter columns of a run (as in ``runs.parquet``) without label and strategy."""
    flat = flat_parameters(scenario)
    return {k: v for k, v in flat.items() if k != "label" and k.split(".")[0] not in STRATEGY_FIELDS}


def strategy_label(scenario):
    """``qp[backend=osqp]``: the strategy and the parameters the run set."""
    params = ",".join(f"{k}={v}" for k, v in sorted(scenario.strategy_params.items()))
    return f"{scenario.strategy}[{params}]" if params else scenario.strategy


def study_scenarios(root):
    """``(spec, {run_id: scenario})`` of a results folder, re-resolved from its manifest's spec.

    Raises
    ------
    SpecError
        Naming the file, if ``runs.parquet`` or ``manifest.json`` is missing
        or ``manifest.json`` is not a JSON object holding the spec.
    """
    root = Path(root)
    path = root / MANIFEST
    if not path.is_file() or not (root / RUNS).is_file():
        raise SpecError(f"{root}: expected {RUNS} and {MANIFEST} written by 'servoreduce run'")
    runs_spec = read_manifest(path).get("spec")
    if not isinstance(runs_spec, dict):
        raise SpecError(f"{path}: no spec recorded (key 'spec'); expected a manifest written by 'servoreduce run'")
    spec, scenarios = parse_spec(from_manifest(runs_spec))
    for plugin in spec.plugins:
        load_plugin(plugin)
    return spec, {run_id(sc): sc for sc in scenarios}


def closed_loop(scenario):
    """Re-simulate a stored run: ``(SimulationResult, RunSetup)``."""
    setup, strategy = build(scenario)
    preview = cached_preview(scenario, setup) if strategy.needs_preview else None
    return simulate(setup, strategy, preview=preview), setup


#: Why a grid point without torque limits has no bound.
UNLIMITED = (
    "no torque limit: the offline optimum would be the unconstrained minimum of the ISE, "
    "not a bound on how a strategy handles saturation"
)


def _is_causal(scenario):
    try:
        return bool(getattr(get_strategy(scenario.strategy), "causal", True))
    except Exception:
        return False


def bound_point(item, max_iter=60, tol=1e-4, plugins=(), backend="riccati"):
    """The bound of one grid point; never raises.

    Parameters
    ----------
    item : tuple
        ``(key, runs)``, ``runs`` a list of ``(run_id, scenario, status, ise)``,
        ``ise`` the stored metric or NaN.
    max_iter, tol, backend
        :func:`reduction.offline.offline_optimum`'s (the spec's ``[bound]``).

    Returns
    -------
    dict
        One row of ``bound.parquet``.
    """
    wall0 = time.perf_counter()
    key, runs = item
    for p in plugins:
        load_plugin(p)
    row = {
        **grid_parameters(runs[0][1]),
        "grid_key": key,
        "ise_bound": np.nan,
        "start_strategy": "",
        "start_run_id": "",
        "ise_start": np.nan,
        "iterations": 0,
        "status": "",
        "message": "",
    }
    ise, results = {}, {}
    try:
        for rid, sc, status, stored in runs:
            if status != "ok":
                ise[rid] = np.nan
            elif np.isfinite(stored):
                ise[rid] = float(stored)
            else:
                results[rid] = closed_loop(sc)
                res, setup = results[rid]
                ise[rid] = integrated_squared_error(res.servo_error, setup.h, setup.weights) if res.success else np.nan
        causal = [(rid, sc) for rid, sc, _, _ in runs if _is_causal(sc) and np.isfinite(ise[rid])]
        if not np.any(np.isfinite(np.asarray(runs[0][1].limits, dtype=float))):
            row.update(status="unlimited", message=UNLIMITED)
        elif not causal:
            row.update(status="no_start", message="no causal strategy run finished")
        else:
            rid, sc = min(causal, key=lambda c: ise[c[0]])
            res, setup = results[rid] if rid in results else closed_loop(sc)
            opt = offline_optimum(setup, res.u[:-1], max_iter=max_iter, tol=tol, backend=backend)
            row.update(
                ise_bound=opt.ise,
                start_strategy=strategy_label(sc),
                start_run_id=rid,
                ise_start=opt.ise_start,
                iterations=opt.iterations,
                status=opt.status,
                message=opt.message,
            )
    except Exception as exc:  # one grid point's failure must not stop the others
        row.update(status="error", message=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")
    row["wall_time"] = time.perf_counter() - wall0
    row["run_ise"] = json.dumps(ise, allow_nan=True)
    return row


def grid_points(runs, scenarios):
    """``[(key, [(run_id, scenario, status, ise)])]`` of the stored runs, by grid point.

    A scenario is matched to its stored run by id, else by its parameters
    (a folder written before a strategy's code, and so its run ids, changed).
    """
    stored = runs.set_index("run_id")
    by_params = {_params_key(r): rid for rid, r in stored.iterrows()}
    has_ise = "ise" in stored.columns
    groups = {}
    for rid, sc in scenarios.items():
        if rid not in stored.index:
            rid = by_params.get(_params_key(flat_parameters(sc)))
            if rid is None:
                continue
        r = stored.loc[rid]
        value = float(r["ise"]) if has_ise and pd.notna(r["ise"]) else np.nan
        groups.setdefault(grid_key(sc), []).append((rid, sc, r["status"], value))
    return list(groups.items())


def _params_key(row):
    """A run's parameters (the columns ``flat_parameters`` writes) as comparable text."""
    keys = [k for k in row.keys() if k == "label" or k.split(".")[0] in PARAMETER_KEYS]
    plain = {k: _plain(row[k]) for k in keys}
    return json.dumps({k: v for k, v in plain.items() if v is not None}, sort_keys=True, default=str)


def _plain(v):
    """Missing as None, every number as a float (a stored int column with gaps is float), the rest as is."""
    v = v.item() if isinstance(v, np.generic) else v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return v
    return None if np.isnan(v) else float(v)


def compute_bound(root, *, max_iter=None, tol=None, backend=None, executor=None, log=None):
    """Write ``bound.parquet`` of a results folder (see the module text) and return it.

    ``max_iter``, ``tol`` and ``backend`` (the QP solver) default to the spec's ``[bound]`` table; the grid
    points are solved on ``executor`` (serial if None), which the caller closes;
    ``log`` receives one line per grid point (``logging``, logger
    ``studies.bound`` at INFO, if None).
    """
    log = log or logger.info
    root = Path(root)
    spec, scenarios = study_scenarios(root)
    runs = read_runs(root / RUNS)
    points = grid_points(runs, scenarios)
    fn = partial(
        bound_point,
        max_iter=spec.bound.max_iter if max_iter is None else max_iter,
        tol=spec.bound.tol if tol is None else tol,
        plugins=tuple(spec.plugins),
        backend=spec.bound.backend if backend is None else backend,
    )
    executor = executor or SerialExecutor()
    rows = []
    try:
        for _, row in executor.map_unordered(fn, points):
            rows.append(row)
            log(
                f"{row['status']:>15}  {row['grid_key']}  ise {row['ise_start']:.4g} -> {row['ise_bound']:.4g} m^2 s"
                f"  from {row['start_strategy'] or '-'}  {row['iterations']} QPs  {row['wall_time']:.1f} s"
            )
    except KeyboardInterrupt:  # Ctrl-C: the finished grid points are kept, with those of an earlier bound
        kept = _keep_earlier(root, rows, [key for key, _ in points])
        _atomic_parquet(_ordered(kept, points), root / BOUND)
        raise BoundInterrupted(root, len(rows), len(points), len(kept) - len(rows)) from None
    table = _ordered(rows, points)
    _atomic_parquet(table, root / BOUND)
    return table


class BoundInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`compute_bound`: ``bound.parquet`` holds the grid points that finished."""

    def __init__(self, root, done, total, earlier):
        before = f" ({earlier} more kept from an earlier bound)" if earlier else ""
        super().__init__(f"{done} of {total} grid points finished and are stored in {Path(root) / BOUND}{before}")
        self.hint = f"rerun `servoreduce bound {root}` to compute every grid point"


def _keep_earlier(root, rows, keys):
    """``rows`` and the rows of an earlier ``bound.parquet`` for the grid points ``keys`` that ``rows`` lack."""
    done = {row["grid_key"] for row in rows}
    try:
        earlier = read_bound(root)
    except Exception:  # an unreadable earlier bound is rewritten with what finished
        earlier = None
    if earlier is None or "grid_key" not in earlier.columns:
        return list(rows)
    missing = earlier[earlier["grid_key"].isin(set(keys) - done)]
    return list(rows) + missing.to_dict("records")


def _ordered(rows, points):
    """The rows as a table in the order of the grid points."""
    order = {key: k for k, (key, _) in enumerate(points)}
    table = pd.DataFrame(rows)
    if len(table):
        table = table.sort_values("grid_key", key=lambda c: c.map(order)).reset_index(drop=True)
    return table


def read_bound(root):
    """``bound.parquet`` of a results folder, or None if there is none."""
    path = Path(root) / BOUND
    return pd.read_parquet(path) if path.is_file() else None


def gap_table(runs, bound):
    """``runs`` with ``grid_key``, ``bound_ise`` (m^2 s) and ``gap = ise / bound_ise`` per run.

    ``ise`` is the runs' stored metric, else the one the bound recorded for the
    run; runs of no grid point in ``bound`` get NaN.
    """
    out = runs.copy()
    key, ise_bound, recorded = {}, {}, {}
    for row in bound.itertuples(index=False):
        for rid, value in json.loads(row.run_ise).items():
            key[rid], ise_bound[rid], recorded[rid] = row.grid_key, row.ise_bound, value
    rid = out["run_id"]
    out["grid_key"] = rid.map(key)
    out["bound_ise"] = rid.map(ise_bound).astype(float)
    ise = rid.map(recorded).astype(float)
    if "ise" in out.columns:
        ise = out["ise"].astype(float).where(out["ise"].notna(), ise)
    out["gap"] = ise / out["bound_ise"]
    return out
