"""The speed targets of the seed cases (issue 11): ``python benchmarks/targets.py [--repeat 3]``.

Whole ``simulate`` runs of ``studies/seed_cases.toml`` (10 s, 5,000 steps), best
of ``--repeat`` rounds or more (the runs timed in turns, rounds for 1 s at least;
:func:`timing.interleaved_runs`) after a warm-up round, per engine when ``simulate`` takes an
``engine`` argument:

* case A (no limit) and case C (``seed``) in µs per closed-loop step, against
  the targets ≤ 10 and ≤ 12 µs/step;
* the saturated ``qp`` step against an unsaturated one: case C run with
  strategy ``qp`` minus case B (``none`` with the same limit: the controller
  never reduces), divided by the number of saturated steps of the ``qp`` run
  (steps where the strategy was called, ``reduction_rounds > 0``), is what a
  saturated step adds; a saturated step costs the unsaturated one (case B's
  µs/step) plus that, target ≤ 2× the unsaturated one;
* case C (``seed``) with actuator dynamics (:data:`ACTUATOR`: delay, known rate
  limit and lag) against plain case C, per step, target ≤ 1.5× (issue 19);
* case A read by 17-bit joint encoders (the coordinates reconstructed by
  Newton each step) and the ``kalman`` estimator (issue 19): µs per step
  against case A's, target ≤ 1.5×.  Its Kalman gain is computed at the
  warm-up run and remembered (``dynamics.estimators.kalman_gain``, ~30 ms
  once per parameter set), as in a study whose runs share the estimator.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from timing import engine_label, engines, fmt_us, interleaved_runs, steps_of

SEED = Path(__file__).resolve().parents[1] / "studies" / "seed_cases.toml"

#: (row title, target) of the printed table.
TARGETS = {
    "A": ("case A (no limit), us/step", "<= 10"),
    "C": ("case C (seed), us/step", "<= 12"),
    "ratio": ("saturated qp step / unsaturated step", "<= 2x"),
    "act_ratio": ("case C with actuator / case C, per step", "<= 1.5x"),
    "sensors": ("case A with 17-bit encoders + kalman / case A", "<= 1.5x"),
}
#: The actuator of the ``C_act`` run: 2 steps of delay, 0.5 N m/s (binds after t = 4 s), a 10 ms lag.
ACTUATOR = {"delay_steps": 2, "rate_limit": 0.5, "time_constant": 0.01}


def seed_kwargs():
    """``(setup, strategy)`` by case: the seed cases, C with ``qp``, with :data:`ACTUATOR`, A with encoders."""
    from dynamics.actuator import Actuator
    from dynamics.sensors import Sensors, resolution_from_bits
    from reduction.registry import make_strategy
    from studies.runner import build
    from studies.spec import load_spec

    _, scenarios = load_spec(SEED)
    kw = {s.label: build(s) for s in scenarios}
    kw["C_qp"] = (kw["C"].setup, make_strategy("qp"))
    kw["C_act"] = (kw["C"].setup.replace(actuator=Actuator(**ACTUATOR)), make_strategy("seed"))
    a = kw["A"].setup
    sensors = Sensors(a.model, encoder_resolution=resolution_from_bits(17), estimator="kalman")
    kw["A_enc"] = (a.replace(measurement=sensors), None)
    return kw


def measure(kw, engine, repeat):
    """Seconds, steps and saturated steps of each seed run with ``engine``, and the derived figures.

    Returns
    -------
    dict
        ``wall`` and ``steps`` by case (``A``, ``B``, ``C``, ``C_qp``), ``saturated``
        (steps of the ``qp`` run with ``reduction_rounds > 0``), ``us`` per step by
        case, ``added_us`` (what a saturated ``qp`` step adds), ``sat_us`` and
        ``ratio`` (saturated / unsaturated), ``errors`` by case.
    """
    out = {"wall": {}, "steps": {}, "us": {}, "errors": {}, "split": {}}
    res_qp = None
    for case, (wall, res, err) in interleaved_runs(kw, engine, repeat).items():
        out["wall"][case] = wall
        out["steps"][case] = steps_of(res) if res is not None else 0
        out["us"][case] = 1e6 * wall / out["steps"][case] if res is not None else float("nan")
        if err:
            out["errors"][case] = err
        else:
            out["split"][case] = (res.controller_time, res.plant_time)
        if case == "C_qp":
            res_qp = res
    out["saturated"] = int((res_qp.reduction_rounds > 0).sum()) if res_qp is not None else 0
    added = (out["wall"]["C_qp"] - out["wall"]["B"]) / out["saturated"] if out["saturated"] else float("nan")
    out["added_us"] = 1e6 * added
    out["sat_us"] = out["us"]["B"] + out["added_us"]
    out["ratio"] = out["sat_us"] / out["us"]["B"]
    out["act_ratio"] = out["us"]["C_act"] / out["us"]["C"]
    out["sensors"] = out["us"]["A_enc"] / out["us"]["A"]
    return out


def report(results):
    """Print the table of the figures and targets, one column per engine."""
    cols = list(results)
    print(f"{'seed cases, whole 10 s runs (best of repeats)':<46}" + "".join(f"{c:>12}" for c in cols) + "   target")
    for case in ("A", "B", "C", "C_qp", "C_act", "A_enc"):
        print(f"{'  ' + case + ' seconds':<46}" + "".join(f"{r['wall'][case]:12.3f}" for r in results.values()))
        split = [r["split"].get(case, (float("nan"),) * 2) for r in results.values()]
        # the compiled loop times itself as a whole (plant nan)
        texts = [f"{c:.3f}+{p:.3f}" if p == p else f"{c:.3f} loop" for c, p in split]
        print(f"{'    controller + plant (s)':<46}" + "".join(f"{t:>12}" for t in texts))

    def row(title, values, target="", digits=1):
        print(f"{title:<46}" + "".join(fmt_us(v, 12, digits) for v in values) + f"   {target}")

    row(TARGETS["A"][0], [r["us"]["A"] for r in results.values()], TARGETS["A"][1])
    row("case B (none, actuators clip), us/step", [r["us"]["B"] for r in results.values()])
    row(TARGETS["C"][0], [r["us"]["C"] for r in results.values()], TARGETS["C"][1])
    row("case C with qp, us/step", [r["us"]["C_qp"] for r in results.values()])
    row("saturated steps of the qp run", [r["saturated"] for r in results.values()], digits=0)
    row("added by a saturated qp step, us", [r["added_us"] for r in results.values()])
    row("saturated qp step (B step + added), us", [r["sat_us"] for r in results.values()])
    row(TARGETS["ratio"][0], [r["ratio"] for r in results.values()], TARGETS["ratio"][1], digits=2)
    row("case C with actuator (delay 2, rate, lag), us/step", [r["us"]["C_act"] for r in results.values()])
    row(TARGETS["act_ratio"][0], [r["act_ratio"] for r in results.values()], TARGETS["act_ratio"][1], digits=2)
    row("case A with 17-bit encoders + kalman, us/step", [r["us"]["A_enc"] for r in results.values()])
    row(TARGETS["sensors"][0], [r["sensors"] for r in results.values()], TARGETS["sensors"][1], digits=2)
    for col, r in results.items():
        for case, err in r["errors"].items():
            print(f"  {col} could not run {case}: {err}")


def figures_rows(results):
    """``(figure, value)`` rows of the table in docs/benchmarks.md."""
    cols = list(results)
    by = " / ".join(cols)

    def join(fn):
        return " / ".join(fn(r) for r in results.values())

    steps = next(iter(results.values()))["steps"]["A"]
    walls = "; ".join(
        (f"{col}: " if len(cols) > 1 else "") + " / ".join(f"{r['wall'][c]:.3f}" for c in "ABC") + " s"
        for col, r in results.items()
    )
    return [
        (f"seed case A / B / C, {steps:,} steps each", walls),
        (f"case A µs/step ({by}); target ≤ 10", join(lambda r: f"{r['us']['A']:.1f}")),
        (f"case C (`seed`) µs/step ({by}); target ≤ 12", join(lambda r: f"{r['us']['C']:.1f}")),
        (
            f"saturated `qp` step / unsaturated step ({by}): (C with `qp` − B) / saturated steps, over B's µs/step; "
            "target ≤ 2×",
            join(lambda r: f"{r['ratio']:.2f}× ({r['sat_us']:.0f} / {r['us']['B']:.0f} µs, {r['saturated']} steps)"),
        ),
        (
            f"case C (`seed`) with actuator delay 2, rate 0.5 N m/s, lag 10 ms / plain case C, per step ({by}); "
            "target ≤ 1.5×",
            join(lambda r: f"{r['act_ratio']:.2f}× ({r['us']['C_act']:.1f} / {r['us']['C']:.1f} µs)"),
        ),
        (
            f"case A with 17-bit encoders + `kalman` / case A, µs/step ({by}); target ≤ 1.5×",
            join(lambda r: f"{r['sensors']:.2f}× ({r['us']['A_enc']:.1f} / {r['us']['A']:.1f} µs)"),
        ),
    ]


def bench_targets(repeat=3, figures=None):
    """Measure and print the seed-case targets per engine; append the docs' table rows to ``figures``."""
    kw = seed_kwargs()
    results = {engine_label(e): measure(kw, e, repeat) for e in engines()}
    report(results)
    if figures is not None:
        figures.extend(figures_rows(results))
    return results


def main(argv=None):
    """Print the table of the targets (``--repeat``)."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--repeat", type=int, default=3)
    bench_targets(p.parse_args(argv).repeat)


if __name__ == "__main__":
    main()
