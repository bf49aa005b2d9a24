"""Results of a study on disk: ``runs.parquet``, ``timeseries.parquet``, ``manifest.json``.

Each finished run is written as ONE part file under ``parts/``
(:mod:`studies.parts`: its time series wide, its run record in the file's
metadata) by one atomic rename, so an interrupted sweep keeps every finished
run and a part is there whole or not at all.  A sweep (``ResultStore(root,
batch=True)``) writes the runs that finish within :data:`BATCH_SECONDS` of
each other as one batch file instead (at most :data:`BATCH_RUNS` runs), so
10^5 runs make about 10^3 files, not 10^5, as soon as a sweep finishes 20
runs a second; a kill -9 then loses at most the runs of the last five
seconds, a Ctrl-C none.  :meth:`ResultStore.consolidate`
merges the parts into the two study files and then deletes them.

The merge streams: ``timeseries.parquet`` is written through a
``pyarrow.parquet.ParquetWriter`` a bounded batch of rows at a time (the
rows of the old file read by batches, those of runs being replaced or not
kept dropped; each part melted into the tidy layout ``run_id, t, signal,
value``), so its memory does not grow with the number of runs.  Only the run
records (about 1 kB a run) are held whole.  Crash safety: both study files
are written under temporary names and renamed, then the parts are deleted;
a crash before the last deletion leaves parts whose runs the next merge puts
in again in place of their earlier copies, so no step loses or doubles a run
(``tests/studies/test_folder_faults.py`` crashes the merge at every step).
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from dynamics.errors import SpecError

from .lock import LOCK, FolderBusy, folder_lock  # noqa: F401  (re-exported: the folder's lock)
from .parts import (
    TIDY,
    find_parts,
    orphans,
    readable,
    records_frame,
    set_aside,
    tmp_name,
    write_batch,
    write_part,
)

RUNS = "runs.parquet"
TIMESERIES = "timeseries.parquet"
MANIFEST = "manifest.json"
#: Key of ``manifest.json``: ``{strategy: its default parameters}`` when the study ran (null for a plugin file).
STRATEGY_DEFAULTS = "strategy_defaults"
#: Rows of ``timeseries.parquet`` gathered before they are written as one row group (bounds the merge's memory).
BATCH_ROWS = 1 << 16

_tmp = tmp_name


def atomic_write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` by an atomic rename."""
    tmp = _tmp(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic_parquet(table, path, compression="zstd"):
    """Write a pyarrow Table or DataFrame to ``path`` by an atomic rename."""
    if isinstance(table, pd.DataFrame):
        table = pa.Table.from_pandas(table, preserve_index=False)
    tmp = _tmp(path)
    try:
        pq.write_table(table, tmp, compression=compression)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


logger = logging.getLogger(__name__)


def read_manifest(path):
    """``manifest.json`` as a dict.

    Raises
    ------
    SpecError
        Naming the file, if it is not UTF-8 JSON or not a JSON object (a list, a number).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: not JSON ({exc}); rerun the study with --resume to rewrite it") from None
    if not isinstance(data, dict):
        raise SpecError(
            f"{path}: expected a JSON object (a manifest written by 'servoreduce run'), got a {type(data).__name__}"
        )
    return data


def read_runs(path):
    """``runs.parquet`` as a DataFrame.

    Raises
    ------
    SpecError
        Naming the file, if it is not a readable Parquet file or has no ``run_id`` column.
    """
    try:
        runs = pd.read_parquet(path)
    except (OSError, pa.ArrowException) as exc:
        raise SpecError(f"{path}: not a readable Parquet file ({exc}); rerun the study with --resume") from None
    if "run_id" not in runs.columns:
        raise SpecError(f"{path}: no run_id column; expected the {RUNS} of a folder written by 'servoreduce run'")
    return runs


class _Batches:
    """Tidy tables gathered and written to ``writer`` as row groups of about :data:`BATCH_ROWS` rows."""

    def __init__(self, writer):
        self.writer, self.tables, self.rows = writer, [], 0

    def add(self, table):
        if table.num_rows:
            self.tables.append(table)
            self.rows += table.num_rows
        if self.rows >= BATCH_ROWS:
            self.flush()

    def flush(self):
        if self.tables:
            self.writer.write_table(pa.concat_tables(self.tables))
        self.tables, self.rows = [], 0


#: A batch of runs (``ResultStore(batch=True)``) is written when it holds this many runs, this many stored
#: values, or this many seconds after its first run finished, whichever comes first.
BATCH_RUNS, BATCH_VALUES, BATCH_SECONDS = 100, 4_000_000, 5.0
#: Environment variable setting :data:`BATCH_SECONDS` for a command (fewer files, or less lost at a kill -9).
BATCH_VARIABLE = "SERVOREDUCE_BATCH_SECONDS"


def batch_seconds():
    """Seconds a batch waits for more runs: ``$SERVOREDUCE_BATCH_SECONDS`` if set (a positive number), else the default.

    Raises
    ------
    SpecError
        The variable is set to something else.
    """
    text = os.environ.get(BATCH_VARIABLE)
    if text is None:
        return BATCH_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise SpecError(f"${BATCH_VARIABLE}: expected a positive number of seconds, got {text!r}")
    return value


#: Row groups (runs) of a batch file the merge reads at a time.
BATCH_GROUPS = 16


class _Pending:
    """Finished runs waiting to be written as one batch file under ``parts`` (a thread writes a late one)."""

    def __init__(self, parts):
        self.parts, self.runs, self.values, self.first = parts, [], 0, None
        self.seconds = batch_seconds()  # checked when the store opens, before any run
        self.lock = threading.Lock()
        self.timer = None

    def add(self, record, timeseries):
        with self.lock:
            self.runs.append((record, timeseries))
            self.values += timeseries.size
            if self.first is None:
                self.first = time.monotonic()
                self.timer = threading.Timer(self.seconds, self.flush)
                self.timer.daemon = True
                self.timer.start()
            full = len(self.runs) >= BATCH_RUNS or self.values >= BATCH_VALUES
        if full:
            self.flush()

    def flush(self):
        with self.lock:
            runs, self.runs, self.values, self.first = self.runs, [], 0, None
            if self.timer is not None:
                self.timer.cancel()
                self.timer = None
            if len(runs) == 1:
                write_part(self.parts, *runs[0])
            elif runs:
                write_batch(self.parts, runs)


class ResultStore:
    """The results folder of one study.

    Parameters
    ----------
    root : path-like
        Folder (created if missing).
    """

    def __init__(self, root, batch=False):
        self.root = Path(root)
        self.parts = self.root / "parts"
        self.root.mkdir(parents=True, exist_ok=True)
        self._batch = _Pending(self.parts) if batch else None

    def save_run(self, record, timeseries):
        """Persist one finished run atomically (``timeseries``: wide, ``t`` then one column per signal).

        With ``batch``, runs that finish within :data:`BATCH_SECONDS` of each
        other go into one file (at most :data:`BATCH_RUNS` runs,
        :data:`BATCH_VALUES` stored values), written at the latest
        :data:`BATCH_SECONDS` after the first of them finished.
        """
        if self._batch is None:
            write_part(self.parts, record, timeseries)
        else:
            self._batch.add(record, timeseries)

    def flush(self):
        """Write the runs waiting for their batch (``save_run`` with ``batch``) now."""
        if self._batch is not None:
            self._batch.flush()

    def finished_ids(self, ok_only=False):
        """Ids of runs stored, consolidated or as parts (``ok_only``: those whose status is ``ok``).

        If ``timeseries.parquet`` is there but unreadable, it is set aside
        and the consolidated runs do not count as stored: ``--resume`` reruns
        them (runs are deterministic), so the merge rebuilds the time series
        of every run it keeps instead of leaving the file unreadable.
        """
        self.flush()
        status = {}
        if self._study_file(RUNS) and not self._timeseries_lost():
            old = pd.read_parquet(self.root / RUNS, columns=["run_id", "status"])
            status.update(zip(old["run_id"], old["status"]))
        status.update((p.run_id, p.record.get("status")) for p in find_parts(self.parts))  # a part is newer
        return {rid for rid, s in status.items() if s == "ok" or not ok_only}

    def consolidate(self, keep=None):
        """Merge part files into ``runs.parquet`` and ``timeseries.parquet``, streaming the time series.

        ``keep`` (set of run ids): drop stored runs not in it, e.g. runs of an
        earlier version of the spec.

        Returns
        -------
        int
            The part files merged (batch files count once).
        """
        self.flush()
        parts = find_parts(self.parts)
        old = pd.read_parquet(self.root / RUNS) if self._study_file(RUNS) else None
        stale = old is not None and keep is not None and not old["run_id"].isin(keep).all()
        if parts or stale:
            merged = list({p.run_id: p for p in reversed(parts)}.values())[::-1]  # a run id twice: the first part
            new_ids = {p.run_id for p in merged}
            frames = [records_frame([p.record for p in merged])]
            if old is not None:
                frames.insert(0, old[~old["run_id"].isin(new_ids)])
            runs = pd.concat([f for f in frames if len(f)] or frames[-1:], ignore_index=True)
            if keep is not None:
                runs = runs[runs["run_id"].isin(keep)]
            self._write_timeseries(merged, set(runs["run_id"]), new_ids, old is not None)
            _atomic_parquet(runs, self.root / RUNS)
        for p in parts:
            p.remove()
        if self.parts.exists():
            for p in orphans(self.parts):
                p.unlink()  # a legacy time series whose run file was merged (or never written)
            if not any(self.parts.iterdir()):
                self.parts.rmdir()
        return len({p.path for p in parts})

    def _write_timeseries(self, parts, ids, new_ids, with_old):
        """Write ``timeseries.parquet`` anew with the rows of the runs ``ids``: old rows (not of ``new_ids``), parts'.

        Read, melted and written a batch at a time: memory does not grow
        with the number of runs (:data:`BATCH_ROWS`).
        """
        path = self.root / TIMESERIES
        tmp = _tmp(path)
        kept_old = pa.array(sorted(ids - new_ids), pa.string())
        try:
            with pq.ParquetWriter(tmp, TIDY, compression="zstd", use_dictionary=["run_id", "signal"]) as writer:
                batches = _Batches(writer)
                if with_old and self._study_file(TIMESERIES):
                    old = pq.ParquetFile(path, pre_buffer=False)  # pre-buffering reads row groups ahead
                    for batch in old.iter_batches(batch_size=BATCH_ROWS, columns=TIDY.names):
                        mask = pc.is_in(batch["run_id"], value_set=kept_old)
                        batches.add(pa.Table.from_batches([batch]).filter(mask).cast(TIDY))
                groups = {}  # batch file -> the row groups of its runs kept: read together, once per file
                for part in parts:
                    if part.run_id not in ids:
                        continue
                    if part.batch:
                        groups.setdefault(part.path, []).extend([] if part.group is None else [part.group])
                    else:
                        for table in part.tidy():
                            batches.add(table)
                for batch_file, kept in groups.items():
                    for start in range(0, len(kept), BATCH_GROUPS):
                        chunk = sorted(kept)[start : start + BATCH_GROUPS]
                        batches.add(pq.ParquetFile(batch_file).read_row_groups(chunk).cast(TIDY))
                batches.flush()
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    def _timeseries_lost(self):
        """Whether ``timeseries.parquet`` is there but unreadable (then set aside, with a warning)."""
        path = self.root / TIMESERIES
        if not path.exists() or readable(path):
            return False
        set_aside(path, self.root / "corrupt", "is not a readable Parquet file; its runs are rerun to rebuild it")
        return True

    def _study_file(self, name):
        """Whether the study file ``name`` is there and readable; an unreadable one is set aside (rerun the runs)."""
        path = self.root / name
        if not path.exists():
            return False
        return readable(path) or set_aside(path, self.root / "corrupt")

    def runs(self):
        return pd.read_parquet(self.root / RUNS)

    def timeseries(self, run_ids=None):
        """Tidy rows of ``run_ids`` (all if None; empty if no time series is stored).

        Raises
        ------
        SpecError
            Naming the file, if ``timeseries.parquet`` does not read.
        """
        path = self.root / TIMESERIES
        if not path.exists():
            return pd.DataFrame(columns=["run_id", "t", "signal", "value"])
        filters = [("run_id", "in", list(run_ids))] if run_ids is not None else None
        try:
            return pd.read_parquet(path, filters=filters)
        except (OSError, pa.ArrowException) as exc:
            raise SpecError(
                f"{path}: not a readable Parquet file ({exc}); rerun the study with --resume to rebuild it"
            ) from None

    def write_manifest(self, manifest):
        atomic_write_text(self.root / MANIFEST, json.dumps(manifest, indent=2, default=str))
