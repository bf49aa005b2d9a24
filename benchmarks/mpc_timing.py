"""Cost of ``mpc`` on the seed case: ``python benchmarks/mpc_timing.py [--limit 0.04] [--speed 3] [k=v ...]``.

Times every call of the strategy in a 10 s seed run (5,000 steps) of the
Python loop, split into gated steps (``u*`` returned) and active steps (the QP
ran), and the whole run: the preview, the controller and the plant.  Then the
same run in the compiled loop (:func:`compiled_steps`): no Python per step, so
its steps are timed from whole runs, a gated step from the same run without a
limit (every step gated) and an active one from the rest.  Best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from mpc_grid import Q0, seed_arm  # noqa: E402

from reduction import RunSetup, simulate  # noqa: E402

simulate_module = importlib.import_module("reduction.loop.simulate")  # the module, not the function it exports
from reduction.loop.preview import nominal_preview  # noqa: E402
from reduction.registry import make_strategy  # noqa: E402
from studies.overrides import parse_value  # noqa: E402


def timed_run(limit, speed, params):
    model, servo = seed_arm(speed)
    strategy = make_strategy("mpc", **params)
    calls = []
    reduce = strategy.reduce

    def timed(task):
        t0 = time.perf_counter()
        red = reduce(task)
        calls.append((time.perf_counter() - t0, red.info.get("active", 0), red.info.get("qp_time_us", 0.0)))
        return red

    strategy.reduce = timed
    steps = []
    base = simulate_module.Controller

    class TimedController(base):  # the whole controller step: CTC solve, B, strategy, reduced solve
        def __call__(self, q0, y0, t):
            t0 = time.perf_counter()
            out = super().__call__(q0, y0, t)
            steps.append(time.perf_counter() - t0)
            return out

    simulate_module.Controller = TimedController
    t0 = time.perf_counter()
    setup = RunSetup(model, servo, Q0, h=0.002, duration=10.0, P=25, D=10, limits=limit, priority=[0, 1])
    preview = nominal_preview(setup, engine="python")
    t_preview = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = simulate(setup, strategy, preview=preview, engine="python")
    t_sim = time.perf_counter() - t0
    simulate_module.Controller = base
    return res, np.array(calls), np.array(steps), t_preview, t_sim


def compiled_steps(limit, speed, params, repeat=3):
    """Closed-loop µs per step of the compiled ``mpc`` (controller and plant): ``(gated, active, share, run, preview)``.

    A run without a limit gates every step: its µs per step is the gated
    step.  The run with ``limit`` has ``n_a`` active steps of ``n``:
    ``(run - (n - n_a) gated) / n_a`` is the mean active step.
    """
    model, servo = seed_arm(speed)
    kw = dict(h=0.002, duration=10.0, P=25, D=10, priority=[0, 1])
    setup = RunSetup(model, servo, Q0, limits=limit, **kw)
    free = RunSetup(model, servo, Q0, **kw)
    nominal_preview(setup, engine="compiled")  # compile, warm up
    t_preview = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        preview = nominal_preview(setup, engine="compiled")
        t_preview.append(time.perf_counter() - t0)
    runs = {}
    for name, s in (("free", free), ("limit", setup)):
        simulate(s, make_strategy("mpc", **params), preview=preview, engine="compiled")  # compile, warm up
        runs[name] = min(
            (simulate(s, make_strategy("mpc", **params), preview=preview, engine="compiled") for _ in range(repeat)),
            key=lambda r: r.controller_time,
        )
    n = runs["limit"].t.size - 1
    n_active = int(runs["limit"].strategy_info.get("active", {"sum": 0})["sum"])
    gated = runs["free"].controller_time / (runs["free"].t.size - 1)
    active = (runs["limit"].controller_time - (n - n_active) * gated) / max(n_active, 1)
    return 1e6 * gated, 1e6 * active, n_active / n, runs["limit"].controller_time, min(t_preview)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--limit", type=float, default=0.04)
    p.add_argument("--speed", type=float, default=3.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("params", nargs="*", metavar="KEY=VALUE")
    args = p.parse_args(argv)
    params = {k: parse_value(v) for k, _, v in (item.partition("=") for item in args.params)}
    timed_run(args.limit, args.speed, params)  # compile and warm up
    best = None
    for _ in range(args.repeat):
        out = timed_run(args.limit, args.speed, params)
        if best is None or out[3] + out[4] < best[3] + best[4]:
            best = out
    res, calls, steps, t_preview, t_sim = best
    active = calls[:, 1] > 0
    us = 1e6 * calls[:, 0]
    print(
        f"mpc {params or 'defaults'} on limit {args.limit} N m, speed {args.speed:g} 1/s: "
        f"{active.sum()} active of {len(calls)} strategy calls"
    )
    for label, mask in (("gated", ~active), ("active", active)):
        if mask.any():
            print(
                f"  {label:6s} reduce(): median {np.median(us[mask]):7.0f} us, "
                f"p90 {np.percentile(us[mask], 90):7.0f} us, "
                f"max {us[mask].max():7.0f} us"
            )
    if active.any():
        print(f"  QP part of active steps: median {np.median(calls[active, 2]):.0f} us")
    for label, mask in (("gated", ~active), ("active", active)):
        if mask.any() and len(steps) == len(calls):  # one strategy call per step
            print(f"  whole controller step, {label:6s}: median {1e6 * np.median(steps[mask]):7.0f} us")
    print(
        f"  run: preview {t_preview:.2f} s + simulate {t_sim:.2f} s (controller {res.controller_time:.2f} s, "
        f"plant {res.plant_time:.2f} s) = {t_preview + t_sim:.2f} s"
    )
    gated, active_us, share, t_run, t_prev = compiled_steps(args.limit, args.speed, params, args.repeat)
    print(
        f"compiled loop, controller + plant per step (targets: controller step gated <= 8 us, active <= 40 us): "
        f"gated {gated:.1f} us, active {active_us:.1f} us (mean), {100 * share:.1f} % active"
    )
    print(
        f"  run (target <= 0.15 s with the preview): compiled preview {t_prev:.3f} s + loop {t_run:.3f} s "
        f"= {t_prev + t_run:.3f} s; Python: {t_preview + t_sim:.2f} s"
    )


if __name__ == "__main__":
    main()
