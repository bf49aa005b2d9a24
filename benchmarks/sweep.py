"""Sweep throughput and memory: ``python benchmarks/sweep.py [--runs N] [--repeat R] [--workers J] [--duration S]``.

Runs about N runs of the bundled limits study (fresh results folders in a
temporary directory) and prints the wall time of the sweep, runs per second,
the overhead per run outside the simulation (expansion, scheduling, storage,
merge) as a share of a run's own time, and the peak resident memory of the
whole process tree (this process, the fork server and the workers), next to
the targets "10,000 runs < 5 min on 2 cores, <= 2 GB" and "2 workers >= 1.9x
one".  Up to 120 runs the study is cut to its first limits (4 strategies x 5
speeds per limit); more runs repeat it over measurement-noise seeds
(``repeat = R`` with a noise of 1e-9 m, ``--repeat`` to choose R), e.g.
``--runs 10000`` is the 120 runs x 84 seeds; ``--duration S`` shortens
each run to S seconds of motion (the arctan's centre at S/2), e.g.
``--runs 100000 --duration 1 --qp-backend active-set --against 10000``
for the 10^5-run target (``qp``'s compiled backend: every run compiled),
which also runs a sweep of 10^4 runs of the same length and prints the ratio
of their runs/s.  The part files the sweep wrote before its merge are the
manifest's ``part_files``.  The speed-up of 2 workers over
1 is measured on the sweep itself up to ``--speedup-runs`` runs (200), on a
separate sweep of that many runs above.  Times are the manifest's phase
timings (expansion, runs, merge), without the final report, which the memory
figure of the whole command includes.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd

from studies.executors import make_executor
from studies.study import run_study

LIMITS = Path(__file__).resolve().parent.parent / "studies" / "limits.toml"
LIMIT_VALUES = [0.02, 0.03, 0.04, 0.05, 0.06, 0.08]
#: Grid points of the limits study per limit (4 strategies x 5 speeds).
PER_LIMIT = 20


def sweep_spec(folder, runs, repeat=None, duration=None, qp_backend=None):
    """The limits study as about ``runs`` runs: its first limits, repeated over ``repeat`` noise seeds.

    ``duration`` (s): each run's length instead of the study's 10 s, the
    arctan's centre at its middle; ``qp_backend``: ``qp``'s backend instead
    of the study's ``osqp`` (``active-set`` has a compiled kernel).

    Returns
    -------
    path : Path
        The spec written into ``folder``.
    repeat : int
        The repetitions (1: the study's own deterministic runs).
    """
    repeat = repeat or max(1, math.ceil(runs / (PER_LIMIT * len(LIMIT_VALUES))))
    n_limits = min(len(LIMIT_VALUES), max(1, round(runs / repeat / PER_LIMIT)))
    text = LIMITS.read_text().replace(f"limits = {LIMIT_VALUES}", f"limits = {LIMIT_VALUES[:n_limits]}")
    if repeat > 1:  # seeds 0..repeat-1 of a measurement noise too small to change the figures
        text = text.replace('measurement = { kind = "backward_difference" }', "measurement = { noise = 1e-9 }")
        text = text.replace("\n[scenario]", f"repeat = {repeat}\n\n[scenario]", 1)
    if duration is not None:
        text = text.replace("duration = 10.0", f"duration = {duration!r}")
        text = text.replace("t_center = 5.0", f"t_center = {duration / 2!r}")
    if qp_backend is not None:
        text = text.replace('backend = "osqp"', f"backend = {qp_backend!r}")
    path = Path(folder) / f"limits_{runs}_{repeat}_{duration}_{qp_backend}.toml"
    path.write_text(text)
    return path, repeat


class TreeMemory:
    """Peak resident memory of this process and all its descendants, sampled every ``interval`` s.

    With psutil the proportional set size (PSS: a page shared by k
    processes counts 1/k in each, so the sum is what the tree holds) of
    every process is summed, or the RSS where PSS is not available (pages
    shared between the fork server and its workers then count in each);
    without psutil the peak is this process's own RSS plus the largest
    child's (``getrusage``).
    """

    def __init__(self, interval=1.0, enabled=True):
        self.interval, self.samples, self._stop = interval, [], threading.Event()
        try:
            import psutil

            self._me = psutil.Process() if enabled else None
        except ImportError:
            self._me = None
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self):
        while not self._stop.is_set():
            rss = 0
            for p in [self._me, *self._me.children(recursive=True)]:
                try:
                    info = p.memory_full_info()
                    rss += getattr(info, "pss", info.rss)
                except Exception:  # a worker that just ended
                    pass
            self.samples.append((time.perf_counter(), rss))
            self._stop.wait(self.interval)

    def __enter__(self):
        if self._me is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self._me is not None:
            self._thread.join()

    def peak(self, until=None):
        """Peak bytes (of the samples taken up to the ``perf_counter`` time ``until``, if given)."""
        if self._me is None:
            usage = (resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
            return sum(usage) * 1024  # kB on Linux
        return max((rss for t, rss in self.samples if until is None or t <= until), default=0)


def timed(spec, workers, folder, memory=True):
    """One sweep: its wall time (expansion, runs, merge), its runs, phase timings and peak memory.

    ``memory``: sample the process tree's memory (every second; reading
    ``/proc/*/smaps`` costs CPU the workers would otherwise have, so the
    1-vs-2 comparison runs without it).
    """
    out = Path(folder) / f"{spec.stem}_j{workers}"
    with TreeMemory(enabled=memory) as memory:
        t0 = time.perf_counter()
        run_study(spec, out, log=lambda *a: None, executor=make_executor("local", workers))
    manifest = json.loads((out / "manifest.json").read_text())
    phases = manifest["timings"]
    wall = phases["expand"] + phases["runs"] + phases["consolidate"]
    runs = pd.read_parquet(out / "runs.parquet", columns=["run_id", "status", "wall_time"])
    return {
        "workers": workers,
        "wall": wall,
        "runs": runs,
        "phases": phases,
        "peak": memory.peak(until=t0 + wall + 0.5),  # the sweep, without the report
        "peak_all": memory.peak(),
        "ts_bytes": (out / "timeseries.parquet").stat().st_size,
        "part_files": manifest["part_files"],
        "steps": round(manifest["spec"]["scenario"]["duration"] / manifest["spec"]["scenario"]["h"]),
    }


def overhead(r):
    """Overhead per run (s) and as a share of a run: (workers x wall - the runs' own time) / runs."""
    n, sim = len(r["runs"]), r["runs"]["wall_time"].sum()
    per = (r["workers"] * r["wall"] - sim) / n
    return per, per / (sim / n)


def report(sweep, repeat, one=None, two=None, against=None):
    """Print the figures of ``sweep``, of the 1-vs-2 comparison (``one``, ``two``) and the ratio to ``against``."""
    n, mb = len(sweep["runs"]), 2**20
    ok = int((sweep["runs"]["status"] == "ok").sum())
    print(
        f"limits study: {n} runs ({ok} ok), {repeat} noise seed(s), {sweep['steps']:,} steps each, "
        f"{sweep['workers']} worker(s)"
    )
    p = sweep["phases"]
    print(
        f"sweep: {sweep['wall']:8.2f} s  {n / sweep['wall']:7.2f} runs/s  (expansion {p['expand']:.2f} s, "
        f"runs {p['runs']:.2f} s, merge {p['consolidate']:.2f} s; timeseries.parquet {sweep['ts_bytes'] / mb:.1f} MB)"
    )
    files = sweep["part_files"]
    print(f"part files before the merge: {files} = {100 * files / n:.2f} per 100 runs   [target <= 1]")
    if against is not None:
        m, ratio = len(against["runs"]), (n / sweep["wall"]) / (len(against["runs"]) / against["wall"])
        print(
            f"{m} runs of the same length: {against['wall']:.2f} s, {m / against['wall']:.2f} runs/s; "
            f"{n} runs / {m} runs: {ratio:.3f} of its runs/s   [target >= 0.9]"
        )
    per, share = overhead(sweep)
    print(f"overhead per run outside the simulation: {per * 1e3:7.1f} ms = {100 * share:5.1f} % of a run's own "
          f"{sweep['runs']['wall_time'].mean():.3f} s (target < 2 % once runs take ~50 ms)")  # fmt: skip
    at_10k = 10_000 / n * sweep["wall"] / 60
    print(
        f"peak memory (PSS) of the process tree: {sweep['peak'] / mb:.0f} MB during the sweep, "
        f"{sweep['peak_all'] / mb:.0f} MB with the report\n  [target: 10,000 runs < 5 min on 2 cores, <= 2 GB; "
        f"at this rate 10,000 runs take {at_10k:.1f} min]"
    )
    if one and two:
        m = len(one["runs"])
        print(
            f"{m} runs: 1 worker {one['wall']:.2f} s ({m / one['wall']:.2f} runs/s), 2 workers {two['wall']:.2f} s "
            f"({m / two['wall']:.2f} runs/s): speed-up {one['wall'] / two['wall']:4.2f}x   [target >= 1.9x]"
        )


def readme(sweep, one, two):
    """Write the figures into the sweep table of docs/benchmarks.md."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from readme_figures import write_block

    n, m = len(sweep["runs"]), len(one["runs"])
    per, share = overhead(one)
    rows = [
        (
            f"limits study ({m} runs): 1 worker / 2 workers",
            f"{m / one['wall']:.2f} / {m / two['wall']:.2f} runs/s ({one['wall'] / two['wall']:.2f}×)",
        ),
        ("overhead per run outside the simulation, 1 worker", f"{per * 1e3:.1f} ms = {100 * share:.1f} % of a run"),
        (
            f"{n} runs, {sweep['workers']} workers: wall time / peak memory (PSS) of the process tree",
            f"{sweep['wall']:.1f} s / {sweep['peak'] / 2**20:.0f} MB",
        ),
    ]
    command = " ".join(["benchmarks/sweep.py", *(argv for argv in sys.argv[1:] if argv != "--readme"), "--readme"])
    table = [f"Measured by `{command}` on {datetime.date.today()} ({os.cpu_count()} cores):", ""]
    path = write_block(
        "sweep-benchmark", "\n".join(table + ["| figure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows])
    )
    print(f"{path.name}: sweep-benchmark block written")


def readme_scale(sweep, against):
    """Write the figures of a sweep and of its ``--against`` sweep into the sweep-scale block of docs/benchmarks.md."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from readme_figures import write_block

    n, m = len(sweep["runs"]), len(against["runs"])
    rate, rate_m, ph = n / sweep["wall"], m / against["wall"], sweep["phases"]
    rows = [
        (f"{n} runs ({sweep['steps']} steps each), {sweep['workers']} workers: wall time (expansion, runs, merge)",
         f"{sweep['wall']:.0f} s ({ph['expand']:.0f} + {ph['runs']:.0f} + {ph['consolidate']:.0f} s)"),
        (f"runs/s; the same sweep of {m} runs; ratio (target ≥ 0.9)", f"{rate:.1f}; {rate_m:.1f}; "
         f"{rate / rate_m:.3f}"),
        ("peak memory (PSS) of the process tree, sweep / with the report (target ≤ 2 GB)",
         f"{sweep['peak'] / 2**20:.0f} / {sweep['peak_all'] / 2**20:.0f} MB"),
        ("part files before the merge (target ≤ 1 per 100 runs)",
         f"{sweep['part_files']} ({100 * sweep['part_files'] / n:.2f} per 100 runs)"),
    ]  # fmt: skip
    command = " ".join(["benchmarks/sweep.py", *(argv for argv in sys.argv[1:] if argv != "--readme"), "--readme"])
    table = [f"Measured by `{command}` on {datetime.date.today()} ({os.cpu_count()} cores):", ""]
    path = write_block(
        "sweep-scale", "\n".join(table + ["| figure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows])
    )
    print(f"{path.name}: sweep-scale block written")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=40, help="about this many runs (multiples of 20; 10000 for the target)")
    p.add_argument("--repeat", type=int, default=None, help="noise seeds to repeat over (default: as needed)")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the sweep (default 2)")
    p.add_argument("--duration", type=float, default=None, help="seconds of motion per run (default: the study's 10)")
    p.add_argument("--qp-backend", default=None, help="qp's backend instead of the study's osqp (e.g. active-set)")
    p.add_argument("--against", type=int, default=None, help="also sweep this many runs and compare runs/s")
    p.add_argument("--speedup-runs", type=int, default=200, help="runs of the 1-vs-2 comparison (0: none)")
    p.add_argument("--readme", action="store_true", help="write the figures into the sweep table of docs/benchmarks.md")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        spec, repeat = sweep_spec(tmp, args.runs, args.repeat, args.duration, args.qp_backend)
        against = None
        if args.against:  # first: the machine as it is when the benchmark starts
            against = timed(sweep_spec(tmp, args.against, None, args.duration, args.qp_backend)[0], args.workers, tmp)
        sweep = timed(spec, args.workers, tmp)
        one = two = None
        if args.speedup_runs:  # its own sweeps, without the memory sampler
            compare = sweep_spec(tmp, args.speedup_runs)[0]
            one, two = timed(compare, 1, tmp, memory=False), timed(compare, 2, tmp, memory=False)
    report(sweep, repeat, one, two, against)
    if args.readme:
        if one is None and against is None:
            p.error("--readme needs the 1-vs-2 comparison (--speedup-runs > 0) or --against")
        if one is not None:
            readme(sweep, one, two)
        if against is not None:
            readme_scale(sweep, against)


if __name__ == "__main__":
    main()
