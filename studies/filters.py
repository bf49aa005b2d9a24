"""``--filter KEY=V1,V2``: the runs of a study whose run-matrix column ``KEY`` takes one of the values.

``KEY`` is a column as ``servoreduce validate`` prints it (``strategy``,
``label``, ``limits``, ``trajectory.speed``, ``strategy_params.mode``, ...);
several filters must all hold.
"""

from __future__ import annotations

import math

from dynamics.errors import SpecError

from .runner import flat_parameters


def _matches(value, wanted):
    """Whether a run-matrix cell equals one of the wanted texts (numbers compared as numbers)."""
    for w in wanted:
        if str(value) == w:
            return True
        try:
            if isinstance(value, (int, float)) and math.isclose(float(value), float(w), rel_tol=1e-12, abs_tol=0.0):
                return True
        except ValueError:
            continue
    return False


def parse_filters(filters):
    """``["strategy=qp,seed", "limits=0.03"]`` -> ``{"strategy": ["qp", "seed"], "limits": ["0.03"]}``."""
    out = {}
    for item in filters:
        key, sep, values = item.partition("=")
        wanted = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key.strip() or not wanted:
            raise SpecError(f"--filter {item!r}: expected KEY=VALUE[,VALUE...], e.g. strategy=qp,seed")
        out.setdefault(key.strip(), []).extend(wanted)
    return out


def filter_folder(root, out, filters):
    """Copy the runs of a results folder that match ``filters`` into ``out`` (for a report of a subset).

    ``runs.parquet``, ``timeseries.parquet`` and ``bound.parquet`` keep the
    matching runs (and their grid points); ``manifest.json`` records the
    filters; ``figures/`` is not copied (the report draws its own).

    Raises
    ------
    SpecError
        A key ``runs.parquet`` has no column for, no run left, ``out`` is ``root``, or a study file
        does not read (named).
    """
    import json
    from pathlib import Path

    import pandas as pd

    from .storage import MANIFEST, RUNS, TIMESERIES, ResultStore, atomic_write_text, read_manifest, read_runs

    root, out = Path(root), Path(out)
    if out.resolve() == root.resolve():
        raise SpecError("--out: a filtered report needs a folder of its own, not the study's")
    runs = read_runs(root / RUNS)
    wanted = parse_filters(filters)
    for key in wanted:
        if key not in runs:
            raise SpecError(f"--filter {key}: runs.parquet has no such column; expected one of {sorted(runs.columns)}")
    keep = runs.apply(lambda r: all(_matches(r[k], v) for k, v in wanted.items()), axis=1)
    if not keep.any():
        raise SpecError(f"--filter {'; '.join(filters)}: matches none of the {len(runs)} runs")
    out.mkdir(parents=True, exist_ok=True)
    runs[keep].to_parquet(out / RUNS, index=False)
    ids = set(runs.loc[keep, "run_id"])
    if (root / TIMESERIES).exists():
        ResultStore(root).timeseries(sorted(ids)).to_parquet(out / TIMESERIES)
    if (root / "bound.parquet").exists():
        bound = pd.read_parquet(root / "bound.parquet")
        bound[bound["run_ise"].map(lambda s: bool(ids & set(json.loads(s))))].to_parquet(out / "bound.parquet")
    manifest = read_manifest(root / MANIFEST) if (root / MANIFEST).exists() else {}
    manifest["report_filters"] = list(filters)
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=2, default=str))
    return out


def copy_folder(root, out):
    """Copy a results folder's study files into ``out`` (``report DIR --out OUT``: the report is written there).

    ``runs.parquet``, ``timeseries.parquet``, ``bound.parquet`` and
    ``manifest.json`` as they are, and, where there is no time series to
    redraw it from (the committed results), ``figures/time_histories.png``
    (and ``time_histories.txt``, the caption's record of what it drew).

    Raises
    ------
    SpecError
        ``out`` is ``root``.
    """
    import shutil
    from pathlib import Path

    from .report.figures import FIGURES
    from .storage import MANIFEST, RUNS, TIMESERIES

    root, out = Path(root), Path(out)
    if out.resolve() == root.resolve():
        raise SpecError("--out: the report of a copy needs a folder of its own, not the study's")
    out.mkdir(parents=True, exist_ok=True)
    for name in (RUNS, TIMESERIES, "bound.parquet", MANIFEST):
        if (root / name).is_file():
            shutil.copyfile(root / name, out / name)
    kept = root / FIGURES / "time_histories.png"
    if not (root / TIMESERIES).is_file() and kept.is_file():
        (out / FIGURES).mkdir(exist_ok=True)
        for f in (kept, kept.with_suffix(".txt")):  # the figure, and its caption's record of what it drew
            if f.is_file():
                shutil.copyfile(f, out / FIGURES / f.name)
    return out


def select(scenarios, filters):
    """The scenarios whose run-matrix columns match every filter (see the module text).

    Raises
    ------
    SpecError
        A key no run has (the known keys listed), or no run left.
    """
    wanted = parse_filters(filters)
    if not wanted:
        return list(scenarios)
    flats = [flat_parameters(s) for s in scenarios]
    known = sorted({k for f in flats for k in f})
    for key in wanted:
        if key not in known:
            raise SpecError(f"--filter {key}: no such run parameter; expected one of {known}")
    kept = [s for s, f in zip(scenarios, flats) if all(_matches(f.get(k), v) for k, v in wanted.items())]
    if not kept:
        shown = "; ".join(f"{k}={','.join(v)}" for k, v in wanted.items())
        raise SpecError(f"--filter {shown}: matches none of the {len(scenarios)} runs")
    return kept
