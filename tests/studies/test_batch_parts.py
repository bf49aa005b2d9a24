"""A sweep's runs stored in batches: one file per about 100 runs, merged like per-run parts, faults set aside."""

import json
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from test_merge_memory import MEASURE, ROOT  # tests/studies is on the path (pytest prepends it)

import studies.storage as storage
from studies.parts import BATCH_SUFFIX, SUFFIX, find_parts
from studies.storage import ResultStore


def _run(i, n=4):
    record = {"run_id": f"r{i:04d}", "status": "ok" if i % 7 else "strategy_failed", "value": float(i)}
    t = np.arange(n) * 0.01
    return record, pd.DataFrame({"t": t, "s1": t + i, "u1": t - i})


def _files(store, suffix):
    return sorted(store.parts.glob(f"*{suffix}")) if store.parts.exists() else []


def _merged(root):
    runs = pd.read_parquet(root / "runs.parquet").sort_values("run_id").reset_index(drop=True)
    ts = pd.read_parquet(root / "timeseries.parquet").sort_values(["run_id", "signal", "t"]).reset_index(drop=True)
    return runs, ts


def test_a_batch_store_writes_one_file_per_batch_and_merges_as_per_run_parts(tmp_path):
    batched, single = ResultStore(tmp_path / "b", batch=True), ResultStore(tmp_path / "s")
    runs = [_run(i) for i in range(250)] + [({"run_id": "empty", "status": "invalid"}, pd.DataFrame({"t": []}))]
    for record, wide in runs:
        batched.save_run(record, wide)
        single.save_run(record, wide)
    batched.flush()
    assert len(_files(batched, BATCH_SUFFIX)) == 3 and not _files(batched, SUFFIX)  # 100 + 100 + 51
    assert len(_files(single, SUFFIX)) == 251
    parts = find_parts(batched.parts)
    assert sorted(p.run_id for p in parts) == sorted(r["run_id"] for r, _ in runs)
    assert batched.finished_ids(ok_only=True) == single.finished_ids(ok_only=True)
    batched.consolidate()
    single.consolidate()
    for a, b in zip(_merged(tmp_path / "b"), _merged(tmp_path / "s")):
        pd.testing.assert_frame_equal(a, b)
    assert not batched.parts.exists()  # every batch removed after the merge


def test_a_batch_is_written_a_second_after_its_first_run_without_more_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(storage, "BATCH_SECONDS", 0.2)
    store = ResultStore(tmp_path, batch=True)
    store.save_run(*_run(1))
    store.save_run(*_run(2))
    assert not _files(store, BATCH_SUFFIX)  # waiting for more
    deadline = time.monotonic() + 10
    while not _files(store, BATCH_SUFFIX) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(_files(store, BATCH_SUFFIX)) == 1
    assert sorted(p.run_id for p in find_parts(store.parts)) == ["r0001", "r0002"]


def test_a_lone_run_is_a_part_file_and_a_full_batch_is_written_at_once(tmp_path, monkeypatch):
    monkeypatch.setattr(storage, "BATCH_RUNS", 3)
    store = ResultStore(tmp_path, batch=True)
    for i in range(3):
        store.save_run(*_run(i))
    assert len(_files(store, BATCH_SUFFIX)) == 1  # full: written by the third save
    store.save_run(*_run(9))
    store.flush()
    assert [p.name for p in _files(store, SUFFIX)] == ["r0009.part.parquet"]


@pytest.mark.parametrize("damage", ["truncated", "no-records", "bad-group"])
def test_a_damaged_batch_is_set_aside_and_the_others_merged(tmp_path, caplog, damage):
    store = ResultStore(tmp_path, batch=True)
    for i in range(6):
        store.save_run(*_run(i))
        if i == 2:
            store.flush()
    store.flush()
    first, second = _files(store, BATCH_SUFFIX)
    if damage == "truncated":
        first.write_bytes(first.read_bytes()[:100])
    elif damage == "no-records":
        pd.DataFrame({"t": [0.0]}).to_parquet(first)
    else:  # a record pointing at a row group the file does not have
        import pyarrow.parquet as pq

        table = pq.read_table(first)
        entries = json.loads(table.schema.metadata[b"servoreduce.runs"])
        entries[0]["group"] = 99
        pq.write_table(table.replace_schema_metadata({b"servoreduce.runs": json.dumps(entries).encode()}), first)
    store.consolidate()
    runs = pd.read_parquet(tmp_path / "runs.parquet")
    assert len(runs) == 3 and "is not a readable batch file" in caplog.text
    assert len(list((tmp_path / "parts" / "corrupt").iterdir())) == 1  # kept for the user, not deleted


def test_the_merge_of_batches_streams(tmp_path):
    """400 runs of 2,000 samples in batches: the merge's peak memory is about that of 50."""
    peaks = {}
    for n in (50, 400):
        store = ResultStore(tmp_path / str(n), batch=True)
        t = np.arange(2000) * 0.005
        for i in range(n):
            wide = pd.DataFrame({"t": t, **{s: np.sin(t * (k + 1) + i) for k, s in enumerate(("s1", "s2", "u1"))}})
            store.save_run({"run_id": f"run{i:05d}", "status": "ok"}, wide)
        store.flush()
        assert len(_files(store, BATCH_SUFFIX)) <= n // 25  # a batch holds up to 4 M values: 666 such runs
        out = subprocess.run([sys.executable, "-c", MEASURE, str(tmp_path / str(n))], capture_output=True, text=True,
                             check=True, cwd=ROOT)  # fmt: skip
        peaks[n] = json.loads(out.stdout)["peak"]
    assert peaks[400] < 1.5 * peaks[50], peaks


def test_the_batch_interval_is_set_by_the_environment_and_checked_before_any_run(tmp_path, monkeypatch):
    from dynamics.errors import SpecError

    monkeypatch.setenv(storage.BATCH_VARIABLE, "0.5")
    assert storage.batch_seconds() == 0.5
    for bad in ("0", "-1", "inf", "soon"):
        monkeypatch.setenv(storage.BATCH_VARIABLE, bad)
        with pytest.raises(SpecError, match="SERVOREDUCE_BATCH_SECONDS: expected a positive number"):
            storage.ResultStore(tmp_path / bad, batch=True)
