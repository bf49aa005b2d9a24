"""The merge of part files streams: its peak memory does not grow with the number of runs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from studies.storage import ResultStore

ROOT = Path(__file__).resolve().parents[2]
SAMPLES, SIGNALS = 2000, ("s1", "s2", "u1", "u2")

# In a fresh process (nothing allocated before): the peak of Arrow's memory pool plus that of Python's
# allocations (numpy's included) while the folder is consolidated, and the growth of the resident set.
MEASURE = """
import json, resource, sys, tracemalloc
import pyarrow as pa
from studies.storage import ResultStore

def rss():
    return int(open("/proc/self/statm").read().split()[1]) * 4096

store = ResultStore(sys.argv[1])
rss0, arrow0 = rss(), pa.default_memory_pool().max_memory()
tracemalloc.start()
store.consolidate()
_, python_peak = tracemalloc.get_traced_memory()
arrow_peak = pa.default_memory_pool().max_memory() - arrow0
rss_peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - rss0
print(json.dumps({"peak": arrow_peak + python_peak, "arrow": arrow_peak, "python": python_peak, "rss": rss_peak}))
"""


def _folder(root, n_runs, previous=0):
    """``previous`` runs already merged into the study files, then ``n_runs`` parts of 2,000 samples x 4 signals."""
    store = ResultStore(root)
    t = np.arange(SAMPLES) * 0.005
    for i in range(previous + n_runs):
        wide = pd.DataFrame({"t": t, **{s: np.sin(t * (k + 1) + i) for k, s in enumerate(SIGNALS)}})
        store.save_run({"run_id": f"run{i:05d}", "status": "ok", "ise": float(i)}, wide)
        if i + 1 == previous:
            store.consolidate()
    return root


def _merge_peak(folder):
    out = subprocess.run(
        [sys.executable, "-c", MEASURE, str(folder)], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return json.loads(out.stdout)


def test_peak_memory_of_the_merge_does_not_grow_with_the_number_of_parts(tmp_path):
    small = _merge_peak(_folder(tmp_path / "small", 50))
    large = _merge_peak(_folder(tmp_path / "large", 400))
    print(f"merge peak, 50 parts: {small}; 400 parts: {large}")
    # 400 parts are 3.2 M tidy rows (about 130 MB as Arrow tables): holding them would be 8x the 50 parts' peak
    assert large["peak"] < 1.5 * small["peak"], (small, large)
    ts = pd.read_parquet(tmp_path / "large" / "timeseries.parquet", columns=["run_id"])
    assert len(ts) == 400 * SAMPLES * len(SIGNALS) and ts["run_id"].nunique() == 400


def test_merging_into_a_large_study_streams_its_old_rows_too(tmp_path):
    """New parts merged into a study of 400 runs: the old timeseries.parquet is read by batches, not whole."""
    small = _merge_peak(_folder(tmp_path / "small", 10, previous=40))
    large = _merge_peak(_folder(tmp_path / "large", 10, previous=400))
    assert large["peak"] < 1.5 * small["peak"], (small, large)
    ts = pd.read_parquet(tmp_path / "large" / "timeseries.parquet", columns=["run_id"])
    assert ts["run_id"].nunique() == 410 and len(ts) == 410 * SAMPLES * len(SIGNALS)
