"""Sweep throughput: ``python benchmarks/sweep.py [--runs N]``.

Runs the first N runs of the bundled limits study with 1 and with 2 worker
processes (fresh results folders), and prints runs per second, the speed-up,
and the overhead per run outside the simulation (expansion, storage,
scheduling) as a share of the run's own time.  Times are the manifest's phase
timings: expansion, runs and merge, without the final figures.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import tempfile
from pathlib import Path

import pandas as pd

from studies.executors import make_executor
from studies.study import run_study

LIMITS = Path(__file__).resolve().parent.parent / "studies" / "limits.toml"


def subset_spec(folder, runs):
    """The limits study cut to its first strategies and limits, about ``runs`` runs."""
    text = LIMITS.read_text()
    # 4 strategies x 5 speeds per limit: keep as many limits as needed
    n_limits = max(1, round(runs / 20))
    limits = [0.02, 0.03, 0.04, 0.05, 0.06, 0.08][:n_limits]
    text = text.replace("limits = [0.02, 0.03, 0.04, 0.05, 0.06, 0.08]", f"limits = {limits}")
    path = Path(folder) / "limits_subset.toml"
    path.write_text(text)
    return path


def timed(spec, workers, folder):
    """Wall time of the sweep without the final figures, its runs, its phase timings."""
    out = Path(folder) / f"j{workers}"
    run_study(spec, out, log=lambda *a: None, executor=make_executor("local", workers))
    phases = json.loads((out / "manifest.json").read_text())["timings"]
    wall = phases["expand"] + phases["runs"] + phases["consolidate"]
    return wall, pd.read_parquet(out / "runs.parquet"), phases


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", type=int, default=40, help="about this many runs (multiples of 20)")
    p.add_argument("--readme", action="store_true", help="write the figures into the README's table")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        spec = subset_spec(tmp, args.runs)
        wall1, runs1, phases = timed(spec, 1, tmp)
        wall2, _, _ = timed(spec, 2, tmp)
    n = len(runs1)
    sim = runs1["wall_time"].sum()
    print(f"limits study, first {n} runs (seed scenario, 5,000 steps each)")
    print(f"1 worker : {wall1:7.2f} s  {n / wall1:6.3f} runs/s")
    print(f"2 workers: {wall2:7.2f} s  {n / wall2:6.3f} runs/s  speed-up {wall1 / wall2:4.2f}x")
    print(
        f"overhead outside the simulation (expansion {phases['expand']:.2f} s, storage, merge "
        f"{phases['consolidate']:.2f} s), serial: {(wall1 - sim) / n * 1e3:6.1f} ms per run "
        f"= {100 * (wall1 - sim) / sim:4.1f}% of the run's own {sim / n:5.3f} s"
    )
    if args.readme:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
        from readme_figures import write_block

        rows = [
            (
                f"limits study ({n} runs): 1 worker / 2 workers",
                f"{n / wall1:.2f} / {n / wall2:.2f} runs/s ({wall1 / wall2:.2f}×)",
            ),
            (
                "overhead per run outside the simulation (expansion, storage, merge)",
                f"{(wall1 - sim) / n * 1e3:.1f} ms = {100 * (wall1 - sim) / sim:.1f} % of a run",
            ),
        ]
        table = [f"Measured by `benchmarks/sweep.py --runs {args.runs} --readme` on {datetime.date.today()}:", ""]
        write_block(
            "sweep-benchmark",
            "\n".join(table + ["| figure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows]),
        )


if __name__ == "__main__":
    main()
