"""Write the generated blocks of the README and the docs: the seed-case figures, the findings tables
(and, from benchmarks/run.py and benchmarks/sweep.py, the speed tables).

A block stands between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` in the file
:data:`BLOCK_FILES` names (the seed-case table in ``README.md``, the findings in
``docs/findings.md``, the benchmarks in ``docs/benchmarks.md``); this script replaces
what is between them, so a figure in the README or the docs is always the output of a
command.  ``tests/test_readme_figures.py`` recomputes the seed block from a fresh
simulation and fails when the README disagrees.

Usage::

    python scripts/readme_figures.py          # re-simulate the seed cases, rewrite the blocks

The ``predictive`` block summarises the committed predictive, robustness,
five-bar and three-link results (``results/``), the ``sensors`` blocks (``docs/sensors.md``) the
committed sensors studies; ``tests/test_readme_figures.py`` recomputes them
from the stored Parquet files.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: The file that holds each generated block.
BLOCK_FILES = {
    "seed-cases": ROOT / "README.md",
    "predictive": ROOT / "docs" / "findings.md",
    "robustness": ROOT / "docs" / "findings.md",
    "benchmarks": ROOT / "docs" / "benchmarks.md",
    "sweep-benchmark": ROOT / "docs" / "benchmarks.md",
    "sweep-scale": ROOT / "docs" / "benchmarks.md",
    "sensors": ROOT / "docs" / "sensors.md",
    "sensors-five-bar": ROOT / "docs" / "sensors.md",
    "spatial": ROOT / "docs" / "systems.md",
}


def seed_case_block(results, limit=0.04, transient=2.0):
    """The Markdown table of the seed cases from their results ``{"A": res, "B": res, "C": res}``."""
    A, B, C = results["A"], results["B"], results["C"]

    def late_max(res, j):
        return np.abs(res.servo_error[res.t >= transient, j]).max() * 1e3  # mm

    s = np.abs(A.servo_error)
    above = np.nonzero(np.any(s >= 2e-4, axis=1))[0]
    settle = A.t[above[-1] + 1]
    clipped = int(np.sum(np.abs(B.u_cmd[:-1, 0]) > limit + 1e-9))
    held = int(C.held[:-1, 0].sum())
    rows = [
        (
            "A",
            "no limit",
            f"peak torque {np.nanmax(np.abs(A.u)):.4f} N m; errors under 0.2 mm from {settle:.2f} s on "
            f"(max {max(late_max(A, 0), late_max(A, 1)):.3f} mm after 2 s)",
        ),
        (
            "B",
            "ignores the limit, actuators clip",
            f"T1 clipped for {clipped} steps; max error after 2 s: s1 {late_max(B, 0):.1f} mm, "
            f"s2 {late_max(B, 1):.1f} mm; T2 peaks at {np.nanmax(np.abs(B.u[:, 1])):.4f} N m",
        ),
        (
            "C",
            "`seed`: hold at the limit, keep s1",
            f"T1 held for {held} steps; T2 recomputed, peak {np.nanmax(np.abs(C.u[:, 1])):.4f} N m; max s1 after 2 s "
            f"{late_max(C, 0):.3f} mm (B: {late_max(B, 0):.1f} mm); s2, the dropped row, peaks at "
            f"{np.abs(C.servo_error[:, 1]).max() * 1e3:.1f} mm",
        ),
    ]
    lines = ["| case | controller | the run (figures written by `scripts/readme_figures.py`) |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def block(text, name):
    """The content of block ``name`` in ``text`` (None if absent)."""
    m = re.search(rf"<!-- {name}:start -->\n(.*?)\n<!-- {name}:end -->", text, re.S)
    return m.group(1) if m else None


def replace_block(text, name, content):
    """``text`` with block ``name`` replaced by ``content``."""
    if block(text, name) is None:
        raise KeyError(f"no block {name!r} in the text")
    pattern = rf"(<!-- {name}:start -->\n).*?(\n<!-- {name}:end -->)"
    return re.sub(pattern, lambda m: m.group(1) + content + m.group(2), text, flags=re.S)


def written_block(name):
    """The content of block ``name`` as it stands in its file (:data:`BLOCK_FILES`; None if absent)."""
    return block(BLOCK_FILES[name].read_text(), name)


def write_block(name, content, path=None):
    """Replace block ``name`` in ``path`` (default: its file in :data:`BLOCK_FILES`); return the path."""
    path = Path(path) if path else BLOCK_FILES[name]
    path.write_text(replace_block(path.read_text(), name, content))
    return path


def seed_results():
    """Simulate the bundled seed cases A, B, C."""
    from reduction import simulate
    from studies.runner import build
    from studies.spec import load_spec

    _, scenarios = load_spec(ROOT / "studies" / "seed_cases.toml")
    return {s.label: simulate(*build(s)) for s in scenarios}


#: Per-step variants of the predictive study and the causal ones the mpc must dominate.
JUDGED = 1e-3  # m: a grid point is judged where the best per-step tail max ||s|| exceeds this


def _ratios(res):
    """Per grid point of results/predictive: (judged, mpc/best max, mpc/best RMS, prio s1 - seed s1, prio/seed s2)."""
    ok = res.ok.set_index(["limits", "trajectory.speed", "variant"]).sort_index()
    per_step = sorted(set(res.ok.loc[res.ok["strategy"] != "mpc", "variant"]))
    out = []
    for point in ok.index.droplevel("variant").unique():
        at = ok.loc[point]
        best = min(per_step, key=lambda v: at.loc[v, "norm_max_late"])
        m, b, p, sd = at.loc["mpc"], at.loc[best], at.loc["mpc[mode=priority]"], at.loc["seed"]
        out.append(
            (
                b["norm_max_late"] > JUDGED,
                m["norm_max_late"] / b["norm_max_late"],
                m["norm_rms_late"] / b["norm_rms_late"],
                p["s1_max_late"] - sd["s1_max_late"],
                p["s2_max_late"] / sd["s2_max_late"],
            )
        )
    return np.array(out, dtype=float)


def _best(values):
    """The best variant of ``values`` (lower is better), or those that tie for it as the report shows them."""
    from studies.report.values import ties_first

    names = ties_first(values)
    return "`" + names[0] + "`" if len(names) == 1 else ", ".join(f"`{v}`" for v in names) + " tie"


def predictive_block(results=ROOT / "results"):
    """The Markdown table of what the committed predictive studies show."""
    from studies import report as rp

    res = rp.load_results(results / "predictive")
    r = _ratios(res)
    j = r[:, 0] > 0
    gaps = res.ok.groupby("variant")["gap"].mean().sort_values()
    per_step = res.ok.loc[res.ok["strategy"] != "mpc"].groupby("variant")["gap"].mean()
    rows = [
        ("grid points where saturation matters (best per-step tail max ‖s‖ > 1 mm)", f"{int(j.sum())} of {j.size}"),
        (
            "`mpc` tail max / RMS ‖s‖ over the best per-step strategy's there: worst, median",
            f"{r[j, 1].max():.2f} / {r[j, 2].max():.2f}, {np.median(r[j, 1]):.2f} / {np.median(r[j, 2]):.2f}",
        ),
        ("the same where it does not matter", f"{r[~j, 1].min():.3f}–{r[~j, 1].max():.3f}"),
        (
            "`mpc[mode=priority]`: tail max s1 against `seed`'s (all points); max s2 over `seed`'s (judged)",
            f"at most {1e6 * r[:, 3].max():+.1f} µm above (down to {-1e3 * r[:, 3].min():.1f} mm below); "
            f"{r[j, 4].min():.2f}–{r[j, 4].max():.2f}",
        ),
        (
            "mean gap to the bound (ISE ratio): `mpc`, best per-step (" + _best(per_step) + "), `seed`",
            f"{gaps['mpc']:.2f}, {per_step.min():.2f}, {gaps['seed']:.2f}",
        ),
        ("smallest gap of any run (the bound is never worse)", f"{res.ok['gap'].min():.3f}"),
    ]
    for study in ("five_bar", "three_link"):
        other = rp.load_results(results / study).ok
        tail = other.groupby("variant")["norm_max_late"].max() * 1e3
        best = tail[[v for v in tail.index if not v.startswith("mpc")]]
        rows.append(
            (
                f"`{study}`: worst tail max ‖s‖ of `mpc`, of the best per-step strategy ({_best(best)})",
                f"{tail['mpc']:.2f} mm, {best.min():.2f} mm",
            )
        )
    lines = ["| what (from `results/`, written by `scripts/readme_figures.py`) | value |", "|---|---|"]
    lines += [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines)


def _spread(runs, variant, column, scale):
    """``mean ± std`` of ``column`` over the runs of ``variant`` (the mean alone for one run)."""
    v = runs.loc[runs["variant"] == variant, column].astype(float) * scale
    return f"{v.mean():.2f} ± {v.std(ddof=1):.2f}" if len(v) > 1 else f"{v.mean():.2f}"


def robustness_block(results=ROOT / "results"):
    """The Markdown table of results/robustness: per case, mpc against the best per-step strategy."""
    from studies import report as rp
    from studies.report.variants import without_label

    res = rp.load_results(results / "robustness")
    ok = res.ok
    lines = [
        "| case (from `results/robustness`) | best per-step: tail max ‖s‖ (mm) | `mpc` | ratio "
        "| `mpc[mode=priority]` s1 / s2 max (mm) | `seed` s1 / s2 max (mm) | `mpc` gap to the bound |",
        "|---|---|---|---|---|---|---|",
    ]
    ok = ok.assign(variant=[without_label(v, lab) for v, lab in zip(ok["variant"], ok["label"])])
    cases = [c["label"] for c in res.manifest["spec"]["cases"]]  # the spec's order
    for case in cases:
        g = ok[ok["label"] == case]
        tail = g.groupby("variant")["norm_max_late"].mean()
        best = min((v for v in tail.index if not v.startswith("mpc")), key=tail.get)
        p = g[g["variant"] == "mpc[mode=priority]"][["s1_max_late", "s2_max_late"]].mean() * 1e3
        sd = g[g["variant"] == "seed"][["s1_max_late", "s2_max_late"]].mean() * 1e3
        lines.append(
            f"| {case} | `{best}` {_spread(g, best, 'norm_max_late', 1e3)} | {_spread(g, 'mpc', 'norm_max_late', 1e3)} "
            f"| {tail['mpc'] / tail[best]:.2f} | {p.iloc[0]:.2f} / {p.iloc[1]:.2f} "
            f"| {sd.iloc[0]:.2f} / {sd.iloc[1]:.2f} "
            f"| {_spread(g, 'mpc', 'gap', 1.0)} |"
        )
    return "\n".join(lines)


def sensors_block(study="sensors", results=ROOT / "results"):
    """The Markdown table of a sensors study: per case, the best per-step strategy against ``mpc``.

    Tail max ‖s‖ is the mean over the noise seeds where a case is repeated;
    ``s1`` is the first priority row's tail max.
    """
    from studies import report as rp
    from studies.report.variants import without_label

    res = rp.load_results(results / study)
    ok = res.ok.assign(variant=[without_label(v, lab) for v, lab in zip(res.ok["variant"], res.ok["label"])])
    lines = [
        f"| case (`results/{study}`) | best per-step: tail max ‖s‖ (mm) | `mpc` | ratio "
        "| `mpc[mode=priority]` s1 max (mm) | `seed` s1 max (mm) |",
        "|---|---|---|---|---|---|",
    ]
    for case in [c["label"] for c in res.manifest["spec"]["cases"]]:  # the spec's order
        g = ok[ok["label"] == case]
        tail = g.groupby("variant")["norm_max_late"].mean() * 1e3
        s1 = g.groupby("variant")["s1_max_late"].mean() * 1e3
        best = min((v for v in tail.index if not v.startswith("mpc")), key=tail.get)
        lines.append(
            f"| {case} | `{best}` {tail[best]:.2f} | {tail['mpc']:.2f} | {tail['mpc'] / tail[best]:.2f} "
            f"| {s1['mpc[mode=priority]']:.3f} | {s1['seed']:.3f} |"
        )
    return "\n".join(lines)


def spatial_block(studies=("delta", "spatial_arm"), results=ROOT / "results"):
    """The Markdown table of the spatial studies: per saturated grid point, the best per-step strategy and ``mpc``.

    A grid point counts as saturated where ``none`` commands a torque beyond
    its limit; the last row per study is its slowest cycle without limits.
    """
    from studies import report as rp

    lines = [
        "| study, cycle (s), limit (N m) | best per-step: tail max ‖s‖ (mm) | `mpc` | ratio | gap: best per-step, "
        "`mpc` | failed |",
        "|---|---|---|---|---|---|",
    ]
    for study in studies:
        res = rp.load_results(results / study)
        ok, runs = res.ok, res.runs
        for (cycle, limit), g in ok.groupby(["trajectory.cycle_time", "limits"]):
            none = g[g["strategy"] == "none"]
            clipped = none[[c for c in none.columns if c.startswith("u") and c.endswith("_clip_steps")]]
            if not np.isfinite(limit) or not (clipped.to_numpy() > 0).any():
                continue
            tail = g.groupby("variant")["norm_max_late"].mean() * 1e3
            gap = g.groupby("variant")["gap"].mean()
            per_step = [v for v in tail.index if not v.startswith("mpc")]
            best, mpc = _best(tail[per_step].round(4)), next(v for v in tail.index if v.startswith("mpc"))
            at = runs[(runs["trajectory.cycle_time"] == cycle) & (runs["limits"] == limit)]
            failed = ", ".join(f"`{v}`" for v in sorted(at.loc[at["status"] != "ok", "strategy"])) or "-"
            lines.append(
                f"| `{study}` {cycle:g}, {limit:g} | {best} {tail[per_step].min():.1f} | {tail[mpc]:.1f} "
                f"| {tail[mpc] / tail[per_step].min():.2f} | {gap[per_step].min():.1f}, {gap[mpc]:.1f} | {failed} |"
            )
        slow = ok[~np.isfinite(ok["limits"])]
        slow = slow[slow["trajectory.cycle_time"] == slow["trajectory.cycle_time"].max()]
        lines.append(
            f"| `{study}` {slow['trajectory.cycle_time'].iloc[0]:g}, no limit | every strategy "
            f"{slow['norm_max_late'].max() * 1e3:.2f} | | | | |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    write_block("seed-cases", seed_case_block(seed_results()))
    write_block("predictive", predictive_block())
    write_block("robustness", robustness_block())
    write_block("sensors", sensors_block("sensors"))
    write_block("sensors-five-bar", sensors_block("sensors_five_bar"))
    write_block("spatial", spatial_block())
    print(
        "README.md: seed-cases block written; docs/findings.md: predictive and robustness blocks; "
        "docs/sensors.md: the sensors blocks; docs/systems.md: the spatial block"
    )
