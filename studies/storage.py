"""Results of a study on disk: ``runs.parquet``, ``timeseries.parquet``, ``manifest.json``.

Each finished run is written at once as two part files under ``parts/``
(time series first, then the run row, each by an atomic rename), so an
interrupted sweep keeps every finished run.  :meth:`ResultStore.consolidate`
merges the parts into the two study files and removes them.
"""

from __future__ import annotations

import json
import logging
import os
import uuid
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from dynamics.errors import ServoreduceError

RUNS = "runs.parquet"
TIMESERIES = "timeseries.parquet"
MANIFEST = "manifest.json"
#: Key of ``manifest.json``: ``{strategy: its default parameters}`` when the study ran (null for a plugin file).
STRATEGY_DEFAULTS = "strategy_defaults"


def _tmp(path):
    """A temporary name beside ``path`` that no other process or call uses (pid and a random part)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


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


def _readable(path):
    """Whether ``path`` is a Parquet file whose footer reads."""
    try:
        pq.read_metadata(path)
        return True
    except (OSError, pa.ArrowException):
        return False


def _set_aside(path, folder):
    """Move an unreadable file into ``folder`` (never delete what a user may want), with a warning; False."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{path.name}.{os.getpid()}.{uuid.uuid4().hex[:6]}"
    os.replace(path, target)
    logger.warning(f"warning: {path} is not a readable Parquet file; set aside as {target}")
    return False


def _ts_part(run_part):
    return run_part.with_name(run_part.name.replace(".run.", ".ts."))


logger = logging.getLogger(__name__)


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

    def finished_ids(self, ok_only=False):
        """Ids of runs stored, consolidated or as parts (``ok_only``: those whose status is ``ok``)."""
        frames = [pd.read_parquet(p, columns=["run_id", "status"]) for p in self._run_parts()]
        if self._study_file(RUNS):
            frames.insert(0, pd.read_parquet(self.root / RUNS, columns=["run_id", "status"]))
        if not frames:
            return set()
        runs = pd.concat(frames).drop_duplicates("run_id", keep="last")  # a part is newer than the merged file
        return set(runs.loc[runs["status"] == "ok", "run_id"] if ok_only else runs["run_id"])

    def _run_parts(self):
        """Run parts whose time-series part is there too (a run part is written last, so it has one).

        A part that is not a readable Parquet file (truncated, foreign) is
        set aside under ``parts/corrupt/`` with a warning naming it.
        """
        if not self.parts.exists():
            return []
        out = []
        for p in sorted(self.parts.glob("*.run.parquet")):
            if _ts_part(p).exists() and all(
                _readable(f) or _set_aside(f, self.parts / "corrupt") for f in (p, _ts_part(p))
            ):
                out.append(p)
        return out

    def consolidate(self, keep=None):
        """Merge part files into ``runs.parquet`` and ``timeseries.parquet``.

        ``keep`` (set of run ids): drop stored runs not in it, e.g. runs of an
        earlier version of the spec.
        """
        run_parts = self._run_parts()
        if not run_parts:
            if keep is not None and (self.root / RUNS).exists():
                self._drop_stale(keep)
            return
        runs = [pd.read_parquet(p) for p in run_parts]
        ts = [pq.read_table(_ts_part(p)) for p in run_parts]
        if self._study_file(RUNS):
            old = pd.read_parquet(self.root / RUNS)
            new_ids = pa.array(sorted(set(pd.concat(runs)["run_id"])))
            runs.insert(0, old[~old["run_id"].isin(new_ids.to_pylist())])
            if self._study_file(TIMESERIES):
                old_ts = pq.read_table(self.root / TIMESERIES)
                ts.insert(0, old_ts.filter(pc.invert(pc.is_in(old_ts["run_id"], value_set=new_ids))))
        runs = pd.concat(runs, ignore_index=True)
        ts = pa.concat_tables([t for t in ts if t.num_rows] or ts[:1], promote_options="default")
        if keep is not None:
            runs = runs[runs["run_id"].isin(keep)]
            ts = ts.filter(pc.is_in(ts["run_id"], value_set=pa.array(sorted(keep))))
        _atomic_parquet(runs, self.root / RUNS)
        _atomic_parquet(ts, self.root / TIMESERIES)
        for p in run_parts:  # the run part first: a crash between the two leaves a time series no run claims
            p.unlink()
            _ts_part(p).unlink(missing_ok=True)
        for p in self.parts.glob("*.ts.parquet"):
            if not p.with_name(p.name.replace(".ts.", ".run.")).exists():
                p.unlink()  # a time series whose run part was merged (or never written)
        if not any(self.parts.iterdir()):
            self.parts.rmdir()

    def _drop_stale(self, keep):
        runs = pd.read_parquet(self.root / RUNS)
        if runs["run_id"].isin(keep).all():
            return
        _atomic_parquet(runs[runs["run_id"].isin(keep)], self.root / RUNS)
        ts = pq.read_table(self.root / TIMESERIES)
        _atomic_parquet(ts.filter(pc.is_in(ts["run_id"], value_set=pa.array(sorted(keep)))), self.root / TIMESERIES)

    def _study_file(self, name):
        """Whether the study file ``name`` is there and readable; an unreadable one is set aside (rerun the runs)."""
        path = self.root / name
        if not path.exists():
            return False
        return _readable(path) or _set_aside(path, self.root / "corrupt")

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


#: The lock file of a results folder: the pid of the one command writing it.
LOCK = ".servoreduce.lock"


class FolderBusy(ServoreduceError):
    """Another live command writes this results folder."""


@contextmanager
def folder_lock(root, create=True):
    """Hold ``root``'s lock while a command writes it: one writer per results folder.

    The lock is a file holding the owner's pid, created exclusively; a lock
    left by a process that is gone (kill -9) is taken over, a live owner's is
    refused with :class:`FolderBusy`.  ``create``: make the folder if it is
    not there (else there is nothing to lock).
    """
    root = Path(root)
    if not create and not root.is_dir():  # nothing there to protect (the command says what is missing)
        yield
        return
    root.mkdir(parents=True, exist_ok=True)
    path = root / LOCK
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            owner = _lock_owner(path)
            if owner is not None and owner != os.getpid() and _alive(owner):
                raise FolderBusy(
                    f"{root}: another servoreduce command (pid {owner}) is writing this folder; wait for it, or "
                    f"remove {path} if no such process is running"
                ) from None
            path.unlink(missing_ok=True)  # a stale lock of a process that is gone
    else:
        raise FolderBusy(f"{root}: could not take the lock {path}")
    with os.fdopen(fd, "w") as f:
        f.write(str(os.getpid()))
    try:
        yield
    finally:
        if _lock_owner(path) == os.getpid():
            path.unlink(missing_ok=True)


def _lock_owner(path):
    try:
        return int(Path(path).read_text().strip() or 0) or None
    except (OSError, ValueError):
        return None


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
