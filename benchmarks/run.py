"""Benchmarks: ``python benchmarks/run.py`` prints the figures the issues ask for.

* microseconds per CTC step (unconstrained and reduced) and per plant step;
* seconds per seed case A, B, C (5,000 steps each), on one core, and the issue-11
  targets: case A <= 10 us/step, case C <= 12 us/step, a saturated ``qp`` step
  <= 2x an unsaturated one (``targets.py``);
* the naive baseline (finite-difference Newton, ``solve_ivp`` plant) against the
  framework on case A, target >= 500x (``naive.py``);
* us per closed-loop step against system size: two_link, three_link, five_bar, delta, spatial_arm
  and a 10-link chain (``systems.py``);
* per strategy variant: cost of ``reduce()``, of the whole saturated step
  (strategy + reduced Newton solves + servo cost) and what it adds over the
  unconstrained CTC step, and seconds for the seed case C run;
* ``mpc`` on seed case C: the whole controller step when the gate returns
  ``u*`` and when the QP runs, the share of active steps, and the run's
  seconds (preview included), as in ``mpc_timing.py``, Python and compiled;
* the offline optimum of one grid point (seed case C, started from the
  ``qp`` run) on one core, as in ``bound.py``.
Timings are the best of several repeats (the minimum is the least noisy).
Where ``reduction.simulate`` takes an ``engine`` argument, whole runs are timed
with ``engine="compiled"`` and ``engine="python"`` side by side.
``--only NAME [NAME ...]`` runs some parts alone (see ``--help``).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import datetime  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from dynamics import CTCStep, Friction, Plant  # noqa: E402
from reduction import simulate  # noqa: E402
from studies.runner import build  # noqa: E402
from studies.spec import load_spec  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scripts"))
sys.path.insert(0, os.path.dirname(__file__))
from readme_figures import ROOT, write_block  # noqa: E402
from timing import best  # noqa: E402

#: (figure, value) rows for the table of docs/benchmarks.md, filled by the benchmarks as they run.
FIGURES = []

SEED = os.path.join(os.path.dirname(__file__), "..", "studies", "seed_cases.toml")


def bench_kernels(repeat):
    _, scenarios = load_spec(SEED)
    setup, _ = build(scenarios[0])
    model, servo = setup.model, setup.servo
    ref = simulate(setup.replace(duration=5.0))
    k = 2000  # a mid-run state, warm start from the step before
    q0, y0, t = ref.q[k], ref.y[k], ref.t[k + 1]
    ctc = CTCStep(model, servo, setup.P, setup.D, setup.h)
    prev = ctc.solve(ref.q[k - 1], ref.y[k - 1], ref.t[k])
    guess = (prev.y, prev.lam, prev.u)
    n = 2000
    held, vals = np.array([True, False]), np.array([0.04, 0.0])
    S = np.eye(2)[[0]]
    step_full = best(lambda: [ctc.solve(q0, y0, t, guess) for _ in range(n)], repeat) / n
    step_red = best(lambda: [ctc.solve(q0, y0, t, guess, held, vals, S) for _ in range(n)], repeat) / n
    sens = best(lambda: [ctc.servo_sensitivity(q0, y0, t, prev) for _ in range(n)], repeat) / n
    plant = Plant(model)
    u = ref.u_cmd[k]
    plant_step = best(lambda: [plant.step(q0, y0, u, setup.h) for _ in range(n)], repeat) / n
    rough = Plant(model, friction=Friction(viscous=0.05, coulomb=0.2, smoothing=0.05))
    friction_step = best(lambda: [rough.step(q0, y0, u, setup.h) for _ in range(n)], repeat) / n
    print(f"CTC step, unconstrained (warm start, {prev.iterations} Newton it.): {1e6 * step_full:8.1f} us")
    print(f"CTC step, reduced (T1 held, S = [1 0])                 : {1e6 * step_red:8.1f} us")
    print(f"task linearization B                                    : {1e6 * sens:8.1f} us")
    print(f"plant step (RK4 + projection)                           : {1e6 * plant_step:8.1f} us")
    print(f"plant step with joint friction                          : {1e6 * friction_step:8.1f} us")
    FIGURES.append(
        (
            f"CTC step, warm start, {prev.iterations} Newton iterations / reduced step",
            f"{1e6 * step_full:.1f} µs / {1e6 * step_red:.1f} µs",
        )
    )
    FIGURES.append(
        ("task linearization `B` / plant step (RK4 + projection)", f"{1e6 * sens:.1f} µs / {1e6 * plant_step:.1f} µs")
    )
    FIGURES.append(("plant step with joint friction (viscous + smooth Coulomb)", f"{1e6 * friction_step:.1f} µs"))


def bench_strategies(repeat):
    """Cost of each strategy variant on a saturated seed step, and per seed run."""
    from dynamics import actuator_bounds
    from reduction import Controller, ServoTask
    from reduction.registry import make_strategy, variants

    _, scenarios = load_spec(SEED)
    setup, seed = build(scenarios[2])  # case C
    model, servo = setup.model, setup.servo
    ref = simulate(setup.replace(duration=4.8), seed)
    k = ref.t.size - 2
    q0, y0, t = ref.q[k], (ref.q[k] - ref.q[k - 1]) / setup.h, ref.t[k + 1]
    ctc = CTCStep(model, servo, setup.P, setup.D, setup.h)
    full = ctc.solve(q0, y0, t)
    lower, upper = actuator_bounds(0.04, model.l)
    B = ctc.servo_sensitivity(q0, y0, t, full)
    task = ServoTask(
        B=B,
        u_star=full.u,
        u_trial=full.u,
        lower=lower,
        upper=upper,
        weights=np.ones(2),
        priority=(0, 1),
        u_prev=full.u,
        held=np.zeros(2, bool),
        held_values=full.u,
        t=t,
    )
    n = 300
    guess = (full.y, full.lam, full.u)
    base = best(lambda: [ctc.solve(q0, y0, t, guess) for _ in range(n)], repeat) / n
    print(f"saturated step at t={t:.3f} s, u* = {full.u.round(4)} N m; unconstrained CTC step {1e6 * base:.1f} us")
    print(f"{'strategy':<34} {'reduce()':>10} {'whole step':>11} {'added':>9} {'seed run':>9}")
    whole = {}
    for name, params in variants():
        strat = make_strategy(name, **params)
        strat(task)  # set up (solver instances, cvxpy compilation)
        red_us = best(lambda: [strat(task) for _ in range(n)], repeat) / n
        c = Controller(ctc, lower, upper, strat)

        def decide():
            for _ in range(n):
                c.guess = guess
                c(q0, y0, t)

        step_us = best(decide, repeat) / n
        res = {}
        wall = best(lambda: res.update(r=simulate(setup, make_strategy(name, **params))), 1)
        label = f"{name} {params}" if params else name
        whole[(name, params.get("backend", params.get("form")))] = step_us
        print(f"{label:<34} {1e6 * red_us:8.1f}us {1e6 * step_us:9.1f}us {1e6 * (step_us - base):7.1f}us {wall:7.2f} s")
    shown = [k for k in whole if k[0] in ("seed", "wls", "qp") and k[1] != "redistributed"]
    FIGURES.append(
        (
            "saturated step with " + " / ".join(f"`{n}`" + (f" ({b})" if b else "") for n, b in shown),
            " / ".join(f"{1e6 * whole[k]:.0f}" for k in shown) + " µs",
        )
    )
    ref = whole[("wls", None)]  # the active-set WLS reaches the same reduction without a QP solver
    backends = (None, "clarabel", "cvxpy", "daqp")
    extra = ", ".join(f"{b or 'osqp'} {1e6 * (whole[('qp', b)] - ref):+.1f} us" for b in backends)
    print(f"QP backends on a saturated step, over the active-set wls (same reduction): {extra}")


def bench_seed_cases(repeat):
    """Seconds and µs per step of the seed cases per engine, against the issue-11 targets (``targets.py``)."""
    from targets import bench_targets

    bench_targets(repeat, FIGURES)


def bench_naive(repeat):
    """The naive baseline against the framework on case A (``naive.py``)."""
    from naive import bench_naive as run

    run(steps=300, repeat=repeat, figures=FIGURES)


def bench_systems(repeat):
    """µs per closed-loop step of the planar and spatial systems and a 10-link chain (``systems.py``)."""
    from systems import bench_systems as run

    run(repeat, figures=FIGURES)


def bench_mpc(repeat):
    """``mpc`` (defaults) on seed case C: controller step gated / active, share active, run seconds."""
    from mpc_timing import compiled_steps, timed_run

    timed_run(0.04, 3.0, {})  # compile and warm up
    runs = [timed_run(0.04, 3.0, {}) for _ in range(repeat)]
    res, calls, steps, t_preview, t_sim = min(runs, key=lambda r: r[3] + r[4])
    active = calls[:, 1] > 0
    gated_us, active_us = (1e6 * np.median(steps[m]) for m in (~active, active))
    print(
        f"mpc on seed case C: {active.sum()} of {active.size} steps active ({100 * active.mean():.1f} %); "
        f"controller step gated {gated_us:.0f} us, active {active_us:.0f} us (median, p90 "
        f"{1e6 * np.percentile(steps[active], 90):.0f} us); run {t_preview:.2f} s preview + {t_sim:.2f} s"
    )
    share = f"{active.sum()} of {active.size} ({100 * active.mean():.1f} %)"
    steps_us = f"{gated_us:.0f} / {active_us:.0f} µs"
    FIGURES.append(("`mpc` controller step, gated / active (median), seed case C", steps_us))
    FIGURES.append(("`mpc` steps active in seed case C", share))
    FIGURES.append(("seed case C with `mpc`, preview + run", f"{t_preview:.2f} + {t_sim:.2f} s"))
    gated, active_c, _, t_run, t_prev = compiled_steps(0.04, 3.0, {}, repeat)
    print(
        f"mpc compiled on seed case C: closed-loop step (controller + plant) gated {gated:.1f} us, active "
        f"{active_c:.1f} us (mean); run {t_prev:.3f} s preview + {t_run:.3f} s"
    )
    steps_c = f"{gated:.0f} / {active_c:.0f} µs"
    FIGURES.append(("`mpc` compiled, closed-loop step gated / active (mean), seed case C", steps_c))
    FIGURES.append(("seed case C with `mpc` compiled, preview + run", f"{t_prev:.3f} + {t_run:.3f} s"))


def bench_bound():
    """The offline optimum of seed case C (limit 0.04 N m, speed 3 1/s) from the ``qp`` run, one core.

    Both QP backends in one run (``bound.py``): the Riccati interior-point
    method (the default) and the sparse Clarabel reference, with the relative
    difference of their optima's ISE.
    """
    from bound import timed_optima

    from reduction.registry import make_strategy

    _, scenarios = load_spec(SEED)
    setup, _ = build(scenarios[2])
    run = simulate(setup, make_strategy("qp"))
    backends = ("riccati", "clarabel")
    timed_optima(setup, run.u[:50], backends, max_iter=1)  # compile / load kernels
    (_, opt, wall, cpu), (_, ref, wall_ref, _) = timed_optima(setup, run.u[:-1], backends)
    rel = abs(opt.ise / ref.ise - 1)
    print(
        f"offline optimum of seed case C from qp: ISE {opt.ise_start:.3e} -> {opt.ise:.3e} m^2 s "
        f"({opt.ise / opt.ise_start:.3f}), {opt.iterations} QPs, {wall:.2f} s ({cpu:.2f} s CPU, {opt.status}); "
        f"clarabel {wall_ref:.2f} s, {ref.iterations} QPs, ISE relative difference {rel:.1e}"
    )
    FIGURES.append(("offline optimum, one grid point (seed case C, 5,000 steps), one core", f"{wall:.1f} s"))
    FIGURES.append(("offline optimum with the Clarabel reference backend, same grid point", f"{wall_ref:.1f} s"))


#: The parts of the benchmark, in the order they run.
PARTS = {
    "kernels": bench_kernels,
    "seed": bench_seed_cases,
    "naive": bench_naive,
    "systems": bench_systems,
    "strategies": bench_strategies,
    "mpc": bench_mpc,
    "bound": lambda repeat: bench_bound(),
}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--only", nargs="+", choices=list(PARTS), metavar="PART", help=f"run only these: {', '.join(PARTS)}")
    p.add_argument("--readme", action="store_true", help="write the figures into the table of docs/benchmarks.md")
    args = p.parse_args(argv)
    if args.readme and args.only:
        p.error("--readme writes the whole table: run every part (drop --only)")
    for name, part in PARTS.items():
        if args.only is None or name in args.only:
            print(f"--- {name}")
            part(args.repeat)
    if args.readme:
        table = [f"Measured by `benchmarks/run.py --readme` on {datetime.date.today()} ({os.cpu_count()} cores):", ""]
        table += ["| figure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in FIGURES]
        path = write_block("benchmarks", "\n".join(table))
        print(f"{path.relative_to(ROOT)}: benchmarks block written")


if __name__ == "__main__":
    main()
