"""Part files: one finished run under ``parts/``, waiting to be merged into the study's files.

A part is one Parquet file, ``parts/<run_id>.part.parquet``, written under a
temporary name and renamed, so it is there whole or not at all.  Its table is
the run's time series, wide (column ``t`` then one float64 column per stored
signal, one row per stored sample; a run that computed nothing has only
``t`` and no row); its run record (one row of ``runs.parquet``) is JSON in
the file's key-value metadata under :data:`RECORD_KEY`.

A *batch* holds several runs that finished close together (a sweep of short
runs writes one file per :data:`studies.storage.BATCH_RUNS` runs rather than
one per run): ``parts/<name>.batch.parquet``, the runs' time series tidy
(:data:`TIDY`), one row group per run, and their records, each with its row
group (None: no sample), as a JSON list in the metadata under
:data:`BATCH_KEY`; written under a temporary name and renamed like a part,
so all of its runs are there or none.  :func:`find_parts` gives one
:class:`Part` per run of a batch.

Folders written before parts were one file hold pairs ``<run_id>.run.parquet``
(the record) and ``<run_id>.ts.parquet`` (tidy rows); :func:`find_parts`
reads them too, a pair counting only when both files are there (the record
was written last).  Any part that is not readable is moved to
``parts/corrupt/`` with a warning naming it.
"""

from __future__ import annotations

import json
import logging
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

logger = logging.getLogger(__name__)

#: Suffix of a part file.
SUFFIX = ".part.parquet"
#: Key of the part's metadata that holds its run record (JSON).
RECORD_KEY = b"servoreduce.run"
#: Suffix of a batch file (several runs); key of its metadata that holds ``[{"record", "group"}]`` (JSON).
BATCH_SUFFIX = ".batch.parquet"
BATCH_KEY = b"servoreduce.runs"
#: Columns and types of the tidy time series (``timeseries.parquet``).
TIDY = pa.schema([("run_id", pa.string()), ("t", pa.float64()), ("signal", pa.string()), ("value", pa.float64())])


def tmp_name(path):
    """A temporary name beside ``path`` that no other process or call uses (pid and a random part)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def _jsonable(value):
    """numpy scalars as Python ones (``json.dumps`` default)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def write_part(folder, record, wide):
    """Write one finished run as ``folder/<run_id>.part.parquet`` by an atomic rename.

    Parameters
    ----------
    folder : Path
        The ``parts/`` folder (created if missing).
    record : dict
        The run's row of ``runs.parquet`` (``run_id`` included).
    wide : pandas.DataFrame
        Its stored samples: ``t`` as index or column, one column per signal.
    """
    folder.mkdir(exist_ok=True)
    meta = {RECORD_KEY: json.dumps(record, default=_jsonable, allow_nan=True).encode()}
    table = _wide_table(wide).replace_schema_metadata(meta)
    path = folder / f"{record['run_id']}{SUFFIX}"
    tmp = tmp_name(path)
    try:
        pq.write_table(table, tmp, compression="snappy")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_batch(folder, runs):
    """Write finished runs as one batch file ``folder/<first run id>-<n>.<random>.batch.parquet`` (atomic rename).

    Parameters
    ----------
    folder : Path
        The ``parts/`` folder (created if missing).
    runs : list of (dict, pandas.DataFrame)
        Each run's record (``run_id`` included) and its stored samples,
        wide (``t`` as index or column, one column per signal).
    """
    folder.mkdir(exist_ok=True)
    tables, entries = [], []
    for record, wide in runs:
        tidy = melt(record["run_id"], _wide_table(wide))
        entries.append({"record": record, "group": len(tables) if tidy.num_rows else None})
        if tidy.num_rows:
            tables.append(tidy)
    meta = {BATCH_KEY: json.dumps(entries, default=_jsonable, allow_nan=True).encode()}
    path = folder / f"{runs[0][0]['run_id']}-{len(runs)}.{uuid.uuid4().hex[:8]}{BATCH_SUFFIX}"
    tmp = tmp_name(path)
    try:
        with pq.ParquetWriter(tmp, TIDY.with_metadata(meta), compression="snappy") as writer:
            for table in tables:
                writer.write_table(table, row_group_size=max(1, table.num_rows))  # one row group per run
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _wide_table(wide):
    """A wide frame (``t`` as index or column, signals) as a pyarrow table of float64 columns, ``t`` first."""
    if "t" not in wide.columns:
        wide = wide.reset_index()
    columns = {"t": np.asarray(wide["t"], dtype=float)}
    columns.update({str(c): np.asarray(wide[c], dtype=float) for c in wide.columns if c != "t"})
    return pa.table(columns)


@dataclass(frozen=True)
class Part:
    """A finished run waiting under ``parts/``: its file(s) and its run record.

    ``legacy``: the pair ``<rid>.run.parquet`` / ``<rid>.ts.parquet`` of a
    folder written before parts were one file (``path`` is the run file).
    ``batch``: a run of a batch file (``path``), its samples in row group
    ``group`` (None: it has none).
    """

    path: Path
    record: dict
    legacy: bool = False
    batch: bool = False
    group: int | None = None

    @property
    def run_id(self):
        return self.record["run_id"]

    def tidy(self):
        """The run's time series as tidy tables in :data:`TIDY` (a few, each of bounded size)."""
        if self.batch:
            if self.group is not None:
                yield pq.ParquetFile(self.path).read_row_group(self.group).cast(TIDY)
            return
        if self.legacy:
            source = pq.ParquetFile(_ts_of(self.path))
            for batch in source.iter_batches(batch_size=1 << 16, columns=TIDY.names):
                yield pa.Table.from_batches([batch]).cast(TIDY)
            return
        yield melt(self.run_id, pq.ParquetFile(self.path).read())

    def remove(self):
        """Delete the part (a legacy pair: its run file first, so no half is ever taken for a whole run).

        A run of a batch deletes the batch: the merge removes every part it
        has merged, so the batch's other runs are merged already.
        """
        if self.batch:
            self.path.unlink(missing_ok=True)
            return
        self.path.unlink()
        if self.legacy:
            _ts_of(self.path).unlink(missing_ok=True)


def melt(rid, wide):
    """A wide part table (``t``, signals) as tidy rows ``run_id, t, signal, value``, signal by signal."""
    names = [c for c in wide.column_names if c != "t"]
    n = wide.num_rows
    t = wide["t"].to_numpy()
    values = [wide[c].to_numpy().astype(float, copy=False) for c in names]
    rows = n * len(names)
    return pa.table(
        [
            pc.take(pa.array([rid], pa.string()), pa.array(np.zeros(rows, dtype=np.int32))),
            pa.array(np.tile(t, len(names)), pa.float64()),
            pc.take(pa.array(names, pa.string()), pa.array(np.repeat(np.arange(len(names), dtype=np.int32), n))),
            pa.array(np.concatenate(values) if values else np.zeros(0), pa.float64()),
        ],
        schema=TIDY,
    )


def _ts_of(run_file):
    return run_file.with_name(run_file.name.replace(".run.", ".ts."))


def set_aside(path, folder, why="is not a readable Parquet file"):
    """Move a file into ``folder`` (never delete what a user may want), with a warning naming it; False."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{path.name}.{os.getpid()}.{uuid.uuid4().hex[:6]}"
    os.replace(path, target)
    logger.warning(f"warning: {path} {why}; set aside as {target}")
    return False


def _record(path):
    """The run record of a part file, or None if it is not a readable part (read from its footer only)."""
    try:
        meta = pq.read_schema(path).metadata or {}
        record = json.loads(meta[RECORD_KEY])
    except (OSError, pa.ArrowException, KeyError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("run_id"), str) else None


def batch_entries(path):
    """The ``[{"record", "group"}]`` of a batch file, or None if it is not a readable batch (from its footer)."""
    try:
        file = pq.ParquetFile(path)
        entries = json.loads((file.schema_arrow.metadata or {})[BATCH_KEY])
        groups = file.num_row_groups
    except (OSError, pa.ArrowException, KeyError, ValueError):
        return None
    ok = isinstance(entries, list) and all(
        isinstance(e, dict)
        and isinstance(e.get("record"), dict)
        and isinstance(e["record"].get("run_id"), str)
        and (e.get("group") is None or (isinstance(e.get("group"), int) and 0 <= e["group"] < groups))
        for e in entries
    )
    return entries if ok else None


def _legacy_record(path):
    """The run record of a legacy run file whose time-series file reads, or None."""
    try:
        pq.read_metadata(_ts_of(path))
        rows = pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException):
        return None
    return rows[0] if len(rows) == 1 and isinstance(rows[0].get("run_id"), str) else None


def find_parts(folder):
    """The parts under ``folder`` (sorted by file name), unreadable ones set aside under ``folder/corrupt/``.

    Returns
    -------
    list of Part
    """
    if not folder.exists():
        return []
    out = []
    for p in sorted(folder.glob(f"*{SUFFIX}")):
        record = _record(p)
        if record is None:
            set_aside(p, folder / "corrupt", "is not a readable part file (Parquet with a run record)")
        else:
            out.append(Part(p, record))
    for p in sorted(folder.glob(f"*{BATCH_SUFFIX}")):
        entries = batch_entries(p)
        if entries is None:
            set_aside(p, folder / "corrupt", "is not a readable batch file (Parquet with run records)")
        else:
            out += [Part(p, e["record"], batch=True, group=e["group"]) for e in entries]
    for p in sorted(folder.glob("*.run.parquet")):
        if not _ts_of(p).exists():
            continue  # its time series was merged and deleted, or the pair is half written: not a run
        record = _legacy_record(p)
        if record is not None:
            out.append(Part(p, record, legacy=True))
        elif all(readable(f) or set_aside(f, folder / "corrupt") for f in (p, _ts_of(p))):
            set_aside(p, folder / "corrupt", "holds no run record")
    return out


def readable(path):
    """Whether ``path`` is a Parquet file whose footer reads."""
    try:
        pq.read_metadata(path)
        return True
    except (OSError, pa.ArrowException):
        return False


def orphans(folder):
    """Legacy time-series files whose run file is gone (merged, or never written): safe to delete."""
    return [p for p in folder.glob("*.ts.parquet") if not p.with_name(p.name.replace(".ts.", ".run.")).exists()]


def records_frame(records):
    """Run records as a ``runs.parquet`` frame (columns in order of first appearance)."""
    return pd.DataFrame.from_records(records) if records else pd.DataFrame({"run_id": pd.Series(dtype=str)})
