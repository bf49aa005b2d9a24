"""Storage at scale: ``python benchmarks/storage.py [--runs N] [--samples K] [--per-run]``.

Stores N tiny fake runs (a record like a real run's, about 40 fields, and K
samples of six signals; no simulation) in a fresh results folder exactly as a
sweep does (``ResultStore(folder, batch=True)``, one
:meth:`~studies.storage.ResultStore.save_run` for each run as it finishes,
so runs finishing within a second share a batch file; ``--per-run``: one
part file per run, as before batches), then times what a sweep and its readers do with them:

- ``save``: writing the N parts (the sweep's storage cost per run);
- ``scan``: :meth:`~studies.storage.ResultStore.finished_ids` over the parts
  (what ``--resume`` reads before it starts);
- ``merge``: :meth:`~studies.storage.ResultStore.consolidate` into
  ``runs.parquet`` and ``timeseries.parquet``;
- ``read runs``: ``runs.parquet`` whole (what ``report`` and ``bound`` read),
  and ``scan`` again, over the merged folder;
- ``read series``: the time series of 10 runs by id (what a report figure reads);
- ``manifest``: writing and reading a manifest that lists the N run ids.

Prints each time, runs per second of ``save``, the number of files under
``parts/`` before the merge and per 100 runs, the folder's size and the
peak resident memory of this process.  ``--json`` prints the figures as one
JSON object instead.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from studies.storage import MANIFEST, RUNS, ResultStore, read_manifest, read_runs  # noqa: E402

#: Signals of a fake run's time series (a two-link arm's default stored set).
SIGNALS = ("s1", "s2", "u1", "u2", "held1", "held2")


def fake_run(k, samples):
    """Run ``k``: ``(record, wide)``, a record shaped like a stored run's and ``samples`` rows of :data:`SIGNALS`."""
    rng = np.random.default_rng(k)
    record = {
        "run_id": f"{k:016x}",
        "label": "",
        "system": "two_link",
        "trajectory.kind": "arctan",
        "trajectory.speed": 1.0 + k % 5,
        "limits": 0.02 + 0.01 * (k % 6),
        "gains.P": 25.0,
        "gains.D": 10.0,
        "h": 0.002,
        "duration": 10.0,
        "measurement.kind": "backward_difference",
        "measurement.noise": 1e-9,
        "measurement.seed": k // 120,
        "strategy": ("seed", "qp", "wls", "none")[k % 4],
        "strategy_params.backend": "active-set",
        "status": "ok",
        "message": "",
        "engine": "compiled",
        "kernels": "0123456789abcdef",
        "wall_time": 0.05,
        "controller_time": 0.03,
        "plant_time": 0.01,
    }
    record.update({f"metric_{j}": float(v) for j, v in enumerate(rng.random(18))})
    t = np.arange(samples) * 0.02
    wide = pd.DataFrame({"t": t, **{s: rng.standard_normal(samples) for s in SIGNALS}})
    return record, wide


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def measure(runs, samples, folder, batch=True):
    """The figures of one benchmark (see the module text) in ``folder``, as a dict."""
    store = ResultStore(folder, batch=batch)
    save = 0.0
    for k in range(runs):  # each fake run made as a worker would hand it over; only the storage is timed
        record, wide = fake_run(k, samples)
        t0 = time.perf_counter()
        store.save_run(record, wide)
        save += time.perf_counter() - t0
    flush, _ = _timed(store.flush)
    save += flush
    files = sum(1 for p in store.parts.rglob("*") if p.is_file())
    scan, ids = _timed(store.finished_ids)
    assert len(ids) == runs
    merge, _ = _timed(store.consolidate)
    read_runs_s, table = _timed(lambda: read_runs(folder / RUNS))
    assert len(table) == runs
    rescan, _ = _timed(store.finished_ids)
    some = list(table["run_id"].iloc[:: max(1, runs // 10)][:10])
    series, rows = _timed(lambda: store.timeseries(some))
    assert set(rows["run_id"]) == set(some)
    manifest = {"study": "storage", "run_ids": list(table["run_id"])}
    write_m, _ = _timed(lambda: store.write_manifest(manifest))
    read_m, back = _timed(lambda: read_manifest(folder / MANIFEST))
    assert len(back["run_ids"]) == runs
    size = sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())
    return {
        "runs": runs,
        "samples": samples,
        "batch": batch,
        "save_s": save,
        "runs_per_s": runs / save,
        "parts_files": files,
        "files_per_100_runs": 100 * files / runs,
        "scan_parts_s": scan,
        "merge_s": merge,
        "read_runs_s": read_runs_s,
        "scan_merged_s": rescan,
        "read_series_10_runs_s": series,
        "write_manifest_s": write_m,
        "read_manifest_s": read_m,
        "folder_mb": size / 1e6,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=100_000, help="fake runs to store (default 100,000)")
    p.add_argument("--samples", type=int, default=50, help="stored samples per run (default 50)")
    p.add_argument("--per-run", action="store_true", help="one part file per run (no batches)")
    p.add_argument("--json", action="store_true", help="the figures as one JSON object")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="servoreduce-storage-") as tmp:
        figures = measure(args.runs, args.samples, Path(tmp) / "study", batch=not args.per_run)
    if args.json:
        print(json.dumps(figures))
        return figures
    f = figures
    print(f"{f['runs']} fake runs of {f['samples']} samples x {len(SIGNALS)} signals")
    how = "batches" if f["batch"] else "one part a run"
    print(f"  save ({how})".ljust(25) + f"{f['save_s']:8.2f} s   {f['runs_per_s']:.0f} runs/s")
    print(f"  files under parts/     {f['parts_files']:8d}     {f['files_per_100_runs']:.1f} per 100 runs")
    print(f"  scan parts (--resume)  {f['scan_parts_s']:8.2f} s")
    print(f"  merge                  {f['merge_s']:8.2f} s")
    print(f"  read runs.parquet      {f['read_runs_s']:8.3f} s   scan merged {f['scan_merged_s']:.3f} s")
    print(f"  read 10 runs' series   {f['read_series_10_runs_s']:8.3f} s")
    print(f"  manifest write / read  {f['write_manifest_s']:8.3f} s / {f['read_manifest_s']:.3f} s")
    print(f"  folder {f['folder_mb']:.1f} MB, peak memory {f['peak_rss_mb']:.0f} MB")
    return figures


if __name__ == "__main__":
    main()
