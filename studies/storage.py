"""Results of a study on disk: ``runs.parquet``, ``timeseries.parquet``, ``manifest.json``.

Each finished run is written at once as two part files under ``parts/``
(time series first, then the run row, each by an atomic rename), so an
interrupted sweep keeps every finished run.  :meth:`ResultStore.consolidate`
merges the parts into the two study files and removes them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

RUNS = "runs.parquet"
TIMESERIES = "timeseries.parquet"
MANIFEST = "manifest.json"
#: Key of ``manifest.json``: ``{strategy: its default parameters}`` when the study ran (null for a plugin file).
STRATEGY_DEFAULTS = "strategy_defaults"


def atomic_write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` by an atomic rename."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _atomic_parquet(table, path, compression="zstd"):
    """Write a pyarrow Table or DataFrame to ``path`` by an atomic rename."""
    if isinstance(table, pd.DataFrame):
        table = pa.Table.from_pandas(table, preserve_index=False)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression=compression)
    os.replace(tmp, path)


class ResultStore:
    """The results folder of one study.

    Parameters
    ----------
    root : path-like
        Folder (created if missing).
    """

    def __init__(self, root):
        self.root = Path(root)
        self.parts = self.root / "parts"
        self.root.mkdir(parents=True, exist_ok=True)

    def save_run(self, record, timeseries):
        """Persist one finished run atomically."""
        self.parts.mkdir(exist_ok=True)
        rid = record["run_id"]
        _atomic_parquet(timeseries, self.parts / f"{rid}.ts.parquet", "snappy")
        _atomic_parquet(pa.Table.from_pylist([record]), self.parts / f"{rid}.run.parquet", "snappy")

    def finished_ids(self):
        """Ids of runs stored, consolidated or as parts."""
        ids = {p.name.split(".")[0] for p in self.parts.glob("*.run.parquet")} if self.parts.exists() else set()
        if (self.root / RUNS).exists():
            ids |= set(pd.read_parquet(self.root / RUNS, columns=["run_id"])["run_id"])
        return ids

    def consolidate(self, keep=None):
        """Merge part files into ``runs.parquet`` and ``timeseries.parquet``.

        ``keep`` (set of run ids): drop stored runs not in it, e.g. runs of an
        earlier version of the spec.
        """
        run_parts = sorted(self.parts.glob("*.run.parquet")) if self.parts.exists() else []
        if not run_parts:
            if keep is not None and (self.root / RUNS).exists():
                self._drop_stale(keep)
            return
        runs = [pd.read_parquet(p) for p in run_parts]
        ts = [pq.read_table(p.with_name(p.name.replace(".run.", ".ts."))) for p in run_parts]
        if (self.root / RUNS).exists():
            old = pd.read_parquet(self.root / RUNS)
            new_ids = pa.array(sorted(set(pd.concat(runs)["run_id"])))
            runs.insert(0, old[~old["run_id"].isin(new_ids.to_pylist())])
            if (self.root / TIMESERIES).exists():
                old_ts = pq.read_table(self.root / TIMESERIES)
                ts.insert(0, old_ts.filter(pc.invert(pc.is_in(old_ts["run_id"], value_set=new_ids))))
        runs = pd.concat(runs, ignore_index=True)
        ts = pa.concat_tables([t for t in ts if t.num_rows] or ts[:1], promote_options="default")
        if keep is not None:
            runs = runs[runs["run_id"].isin(keep)]
            ts = ts.filter(pc.is_in(ts["run_id"], value_set=pa.array(sorted(keep))))
        _atomic_parquet(runs, self.root / RUNS)
        _atomic_parquet(ts, self.root / TIMESERIES)
        for p in run_parts:
            p.with_name(p.name.replace(".run.", ".ts.")).unlink(missing_ok=True)
            p.unlink()
        if not any(self.parts.iterdir()):
            self.parts.rmdir()

    def _drop_stale(self, keep):
        runs = pd.read_parquet(self.root / RUNS)
        if runs["run_id"].isin(keep).all():
            return
        _atomic_parquet(runs[runs["run_id"].isin(keep)], self.root / RUNS)
        ts = pq.read_table(self.root / TIMESERIES)
        _atomic_parquet(ts.filter(pc.is_in(ts["run_id"], value_set=pa.array(sorted(keep)))), self.root / TIMESERIES)

    def runs(self):
        return pd.read_parquet(self.root / RUNS)

    def timeseries(self, run_ids=None):
        """Tidy rows of ``run_ids`` (all if None; empty if no time series is stored)."""
        path = self.root / TIMESERIES
        if not path.exists():
            return pd.DataFrame(columns=["run_id", "t", "signal", "value"])
        filters = [("run_id", "in", list(run_ids))] if run_ids is not None else None
        return pd.read_parquet(path, filters=filters)

    def write_manifest(self, manifest):
        atomic_write_text(self.root / MANIFEST, json.dumps(manifest, indent=2, default=str))
