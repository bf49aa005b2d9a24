"""The ``mpc`` claims on the seed arm: ``python benchmarks/mpc_grid.py [-j 2] [--mpc k=v ...]``.

Grid: limits {0.02, 0.03, 0.04, 0.06} N m x arctan speed {1, 3, 5} 1/s (seed
case otherwise).  Per grid point: the best per-step strategy among ``qp``,
``wls``, ``seed``, ``none`` by tail max ||s|| (t > 2 s, Euclidean norm over
the servo rows), its tail max and RMS ||s||, ``mpc``'s, their ratios; and
``mpc[mode=priority]``'s max |s1|, |s2| (t > 2 s) against ``seed``'s.
Claims (checked where the best per-step tail max exceeds 1 mm): both ratios
<= 0.8 at every such point, median ratio <= 0.6; priority mode max s1 <=
seed's, max s2 well below seed's.  Prints a markdown table and timings.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

import dynamics  # noqa: E402
from reduction import RunSetup, simulate  # noqa: E402
from reduction.registry import make_strategy  # noqa: E402
from studies.overrides import parse_value  # noqa: E402

LIMITS = (0.02, 0.03, 0.04, 0.06)
SPEEDS = (1.0, 3.0, 5.0)
PER_STEP = ("qp", "wls", "seed", "none")
Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]
T_TAIL = 2.0
#: Grid points whose best per-step tail max ||s|| is below this (m) are not judged.
JUDGED = 1e-3


def seed_arm(speed):
    """The seed arm and its servo constraints on the arctan path of ``speed`` (1/s)."""
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=speed, t_center=5.0, x_center=0.0, y=-0.6)
    return model, dynamics.PointTracking(model.n, model.point_names.index("end"), path)


def run(limit, speed, name, params=None, duration=10.0):
    """One seed run; returns the simulation result."""
    model, servo = seed_arm(speed)
    strategy = None if name == "none" else make_strategy(name, **(params or {}))
    return simulate(
        RunSetup(model, servo, Q0, h=0.002, duration=duration, P=25, D=10, limits=limit, priority=[0, 1]),
        strategy=strategy,
    )


def tail_metrics(res, t_tail=T_TAIL):
    """``(max ||s||, RMS ||s||, max |s1|, max |s2|)`` (m) after ``t_tail``."""
    s = res.servo_error[res.t > t_tail]
    norm = np.linalg.norm(s, axis=1)
    return (
        float(norm.max()),
        float(np.sqrt(np.mean(norm**2))),
        float(np.abs(s[:, 0]).max()),
        float(np.abs(s[:, 1]).max()),
    )


def _job(args):
    limit, speed, name, params = args
    t0 = time.perf_counter()
    res = run(limit, speed, name, params)
    wall = time.perf_counter() - t0
    ok = res.status == "ok"
    bounded = bool(np.nanmax(np.abs(res.u_cmd)) <= limit + 1e-9) if name != "none" else True
    info = {k: v["sum"] for k, v in res.strategy_info.items()}
    return (limit, speed, name, tuple(sorted((params or {}).items()))), dict(
        metrics=tail_metrics(res), ok=ok, bounded=bounded, wall=wall, info=info
    )


def grid(mpc_params, workers=1, limits=LIMITS, speeds=SPEEDS):
    """Run every strategy on every grid point; ``{(limit, speed, name, params): outcome}``."""
    jobs = []
    for limit in limits:
        for speed in speeds:
            jobs += [(limit, speed, n, {}) for n in PER_STEP]
            jobs += [(limit, speed, "mpc", dict(mpc_params)), (limit, speed, "mpc", {**mpc_params, "mode": "priority"})]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            return dict(pool.map(_job, jobs))
    return dict(map(_job, jobs))


def table(results, mpc_params, limits=LIMITS, speeds=SPEEDS):
    """Markdown rows, the judged ratios (max, RMS) and the priority mode's (s1 - seed's s1, s2 / seed's s2)."""
    key = lambda lim, sp, n, p=None: (lim, sp, n, tuple(sorted((p or {}).items())))  # noqa: E731
    rows, ratios, priority = [], [], []
    head = (
        "| limit N m | speed 1/s | best per-step | its max / RMS mm | mpc max / RMS mm | ratio max / RMS "
        "| priority s1 / s2 mm | seed s1 / s2 mm | s2 ratio |"
    )
    rows.append(head)
    rows.append("|" + "---|" * 9)
    for lim in limits:
        for sp in speeds:
            per = {n: results[key(lim, sp, n)]["metrics"] for n in PER_STEP}
            best = min(per, key=lambda n: per[n][0])
            b = per[best]
            m = results[key(lim, sp, "mpc", mpc_params)]["metrics"]
            pr = results[key(lim, sp, "mpc", {**mpc_params, "mode": "priority"})]["metrics"]
            sd = per["seed"]
            judged = b[0] > JUDGED
            rmax, rrms = m[0] / b[0], m[1] / b[1]
            if judged:
                ratios.append((rmax, rrms))
            mark = "" if judged else " (not judged)"
            rows.append(
                f"| {lim} | {sp:g} | {best}{mark} | {1e3 * b[0]:.2f} / {1e3 * b[1]:.2f} "
                f"| {1e3 * m[0]:.2f} / {1e3 * m[1]:.2f} | {rmax:.2f} / {rrms:.2f} "
                f"| {1e3 * pr[2]:.3f} / {1e3 * pr[3]:.2f} | {1e3 * sd[2]:.3f} / {1e3 * sd[3]:.2f} "
                f"| {pr[3] / sd[3]:.2f} |"
            )
            if judged:
                priority.append((pr[2] - sd[2], pr[3] / sd[3]))
    return rows, ratios, priority


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-j", type=int, default=1, help="worker processes")
    p.add_argument("--mpc", nargs="*", default=[], metavar="KEY=VALUE", help="mpc parameters")
    args = p.parse_args(argv)
    params = {k: parse_value(v) for k, _, v in (item.partition("=") for item in args.mpc)}
    t0 = time.perf_counter()
    results = grid(params, args.j)
    rows, ratios, priority = table(results, params)
    print(f"mpc parameters: {params or 'defaults'}")
    print("\n".join(rows))
    r = np.array(ratios)
    print(
        f"\njudged points: {len(r)}; worst ratio max {r[:, 0].max():.2f}, RMS {r[:, 1].max():.2f}; "
        f"median max {np.median(r[:, 0]):.2f}, RMS {np.median(r[:, 1]):.2f}"
    )
    pr = np.array(priority)
    print(
        f"priority mode: max s1 - seed's max s1 at most {1e6 * pr[:, 0].max():+.1f} um; "
        f"max s2 / seed's: {pr[:, 1].min():.2f}..{pr[:, 1].max():.2f}"
    )
    bad = [k for k, v in results.items() if not (v["ok"] and v["bounded"])]
    print(f"runs failed or out of bounds: {bad or 'none'}")
    mpc_walls = [v["wall"] for k, v in results.items() if k[2] == "mpc"]
    print(
        f"mpc run wall time (s): median {np.median(mpc_walls):.2f}, max {max(mpc_walls):.2f}; "
        f"grid {time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
