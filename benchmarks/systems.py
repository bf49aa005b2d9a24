"""Cost per closed-loop step against system size: ``python benchmarks/systems.py [--repeat 3] [--duration 10]``.

For ``two_link`` (seed case A), ``three_link`` and ``five_bar`` (the scenarios of
``studies/three_link.toml`` and ``studies/five_bar.toml``), the spatial ``delta``
and ``spatial_arm`` (the first scenarios of ``studies/delta.toml`` and
``studies/spatial_arm.toml``) and a 10-link serial chain (:func:`chain.chain`),
all without torque limits (strategy ``none``):
the whole ``simulate`` run divided by its steps, best of ``--repeat`` rounds
(the systems timed in turns) after a warm-up round (numba cache warm), per engine when ``simulate`` takes an
``engine`` argument.  Prints n, m, l and µs per step.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from chain import chain
from timing import engine_label, engines, fmt_us, interleaved_runs, steps_of

STUDIES = Path(__file__).resolve().parents[1] / "studies"
#: System -> (bundled study, label of its case; None for the first scenario).
STUDY_OF = {
    "two_link": ("seed_cases.toml", "A"),
    "three_link": ("three_link.toml", None),
    "five_bar": ("five_bar.toml", None),
    "delta": ("delta.toml", None),
    "spatial_arm": ("spatial_arm.toml", None),
}


def study_case(system):
    """``(setup, None)`` of the bundled scenario of ``system``, without limits and strategy.

    Raises
    ------
    KeyError
        If ``system`` has no entry in :data:`STUDY_OF`.
    """
    from studies.runner import build
    from studies.spec import load_spec

    spec, label = STUDY_OF[system]
    _, scenarios = load_spec(STUDIES / spec)
    scenario = next(s for s in scenarios if label is None or s.label == label)
    if scenario.system != system:
        raise ValueError(f"{spec}: expected a {system} scenario, got {scenario.system}")
    return build(scenario).setup.replace(limits=np.inf), None


def cases(links=10, duration=None):
    """``(name, (setup, None))`` of the benchmarked systems, smallest first."""
    out = [(name, study_case(name)) for name in STUDY_OF]
    out.append((f"chain{links}", (chain(links), None)))
    if duration is not None:
        out = [(name, (setup.replace(duration=duration), None)) for name, (setup, _) in out]
    return out


def bench_systems(repeat=3, duration=None, figures=None):
    """Print n, m, l and µs per closed-loop step per system and engine.

    Parameters
    ----------
    repeat : int
        Best of this many rounds of whole runs (after a warm-up round).
    duration : float or None
        Simulated time (s) of each run; None for the scenario's (10 s).
    figures : list or None
        ``(figure, value)`` rows for docs/benchmarks.md are appended here.

    Returns
    -------
    dict
        ``{system: {"nml": (n, m, l), engine: us_per_step}}``.
    """
    cols = [engine_label(e) for e in engines()]
    kws = dict(cases(duration=duration))
    runs = {col: interleaved_runs(kws, engine, repeat) for engine, col in zip(engines(), cols)}
    print(f"{'system':<12} {'n':>3} {'m':>3} {'l':>3} {'steps':>6} " + " ".join(f"{c + ' us/step':>18}" for c in cols))
    table = {}
    for name, (setup, _) in kws.items():
        model = setup.model
        row = {"nml": (model.n, model.m, model.l)}
        done = [runs[c][name][1] for c in cols if runs[c][name][1] is not None]
        steps = steps_of(done[0]) if done else 0
        for col in cols:
            wall, res, _ = runs[col][name]
            row[col] = 1e6 * wall / steps_of(res) if res is not None else float("nan")
        table[name] = row
        errors = "; ".join(f"{c}: {runs[c][name][2]}" for c in cols if runs[c][name][2])
        figs = " ".join(f"{fmt_us(row[c], 18)}" for c in cols)
        print(f"{name:<12} {model.n:>3} {model.m:>3} {model.l:>3} {steps:>6} {figs}  {errors}")
    if figures is not None:
        for name, v in table.items():
            n, m, l = v["nml"]
            title = f"closed-loop step, {name} (n={n}, m={m}, l={l}), no limits ({' / '.join(cols)})"
            figures.append((title, " / ".join(f"{v[c]:.1f}" for c in cols) + " µs"))
    return table


def main(argv=None):
    """Print the table (``--repeat``, ``--duration``)."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--duration", type=float, default=None, help="simulated time per run (s); default the scenario's")
    args = p.parse_args(argv)
    bench_systems(args.repeat, args.duration)


if __name__ == "__main__":
    main()
