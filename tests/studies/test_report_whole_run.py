"""The report judges strategies over whole runs: gap to the offline optimum, repetitions with spread."""

import json

import numpy as np
import pandas as pd
import pytest

from studies import report as rp
from studies.cli import main

Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"
BASE = (
    '[scenario]\nlimits = 0.03\ntrajectory = {{ kind = "arctan", speed = 3.0 }}\nduration = {duration}\n'
    f"priority = [0, 1]\ninitial_state = {{{{ q = {Q0} }}}}\n"
)


@pytest.fixture(scope="module")
def bounded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bounded")
    spec = tmp / "bounded.toml"
    spec.write_text(
        'name = "bounded"\n'
        + BASE.format(duration=5.6)
        + '[axes.product]\nlimits = [0.03, 0.04]\n[[strategies]]\nname = "seed"\n[[strategies]]\nname = "qp"\n'
        "[bound]\nenabled = true\nmax_iter = 8\n"
    )
    out = tmp / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    return out


def test_whole_run_table_ranks_by_the_gap_to_the_bound(bounded):
    res = rp.load_results(bounded)
    table = rp.whole_run_table(res)
    bound = pd.read_parquet(bounded / "bound.parquet")
    runs = pd.read_parquet(bounded / "runs.parquet")
    assert len(bound) == 2 and set(bound["status"]) <= {"converged", "iteration_limit"}
    gaps = {}
    for strategy, g in runs.groupby("strategy"):
        ratio = [r.ise / bound.loc[bound["run_ise"].str.contains(r.run_id), "ise_bound"].item() for r in g.itertuples()]
        assert min(ratio) >= 1 - 1e-9  # the bound is never worse than a strategy
        gaps[strategy] = float(np.mean(ratio))
    col = "gap to the bound (ISE ratio) mean"
    for v in ("seed", "qp"):
        assert table.loc[v, col] == pytest.approx(gaps[v], rel=1e-12)
    order = [v for v in table.index if v != rp.BOUND_ROW]
    assert order == sorted(gaps, key=gaps.get)
    assert table.loc[order[0], "rank"] == "1" and table.loc[rp.BOUND_ROW, "rank"] == "-"
    assert table.loc[rp.BOUND_ROW, col] == 1.0
    md = (bounded / "report.md").read_text()
    assert "## Whole runs" in md and rp.BOUND_ROW in md


def test_gap_per_grid_point_traces_to_the_runs_and_marks_the_smallest(bounded):
    res = rp.load_results(bounded)
    table = rp.gap_grid_table(res)
    runs = res.ok.set_index(["limits", "variant"])
    assert list(table.index) == ["limits=0.03", "limits=0.04"]
    for point, limit in zip(table.index, (0.03, 0.04)):
        for v in ("seed", "qp"):
            assert table.loc[point, v] == pytest.approx(runs.loc[(limit, v), "gap"], rel=1e-12)
        assert table.loc[point, "best"] == min(("seed", "qp"), key=lambda v: table.loc[point, v])
        assert table.loc[point, "bound ISE (mm^2 s)"] == pytest.approx(1e6 * runs.loc[(limit, "qp"), "bound_ise"])
    frame, best = rp.gap_display(table)
    for i, column in best:
        assert frame.loc[i, column].startswith("**")
    assert len(best) >= 2  # one per row at least
    assert "### Gap to the bound per grid point" in (bounded / "report.md").read_text()


def test_repetitions_over_noise_seeds_show_mean_and_spread(tmp_path):
    spec = tmp_path / "rep.toml"
    spec.write_text(
        'name = "rep"\nrepeat = 3\n'
        + BASE.format(duration=2.4)
        + '[[cases]]\nlabel = "quiet"\n[[cases]]\nlabel = "noisy"\nmeasurement = { noise = 1e-5 }\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert sorted(runs.groupby("label").size().items()) == [
        ("noisy", 3),
        ("quiet", 1),
    ]  # the quiet run is deterministic
    res = rp.load_results(out)
    assert not any(a.name.startswith("measurement.seed") for a in res.axes)  # repetitions are not an axis
    table = rp.repetition_table(res)
    row = table.set_index("case").loc["noisy"]
    noisy = runs[runs["label"] == "noisy"]["norm_max_late"] * 1e3
    assert row["n"] == 3
    assert row["mean"] == pytest.approx(noisy.mean()) and row["std"] == pytest.approx(noisy.std(ddof=1))
    assert row["min"] == pytest.approx(noisy.min()) and row["max"] == pytest.approx(noisy.max())
    assert row["std"] > 0  # the seeds do differ
    assert "## Repetitions" in (out / "report.md").read_text()
    assert json.loads((out / "manifest.json").read_text())["spec"]["repeat"] == 3


def test_the_verdict_is_computed_from_the_runs(bounded):
    from studies.report.verdict import verdict

    res = rp.load_results(bounded)
    lines = verdict(res)
    gaps = res.ok.groupby("variant")["gap"].mean().sort_values()
    first = next(x for x in lines if x.startswith("- **gap"))
    assert f"`{gaps.index[0]}` (mean {rp.fmt(gaps.iloc[0])})" in first
    assert f"{rp.fmt(gaps.iloc[1] / gaps.iloc[0])}x better than `{gaps.index[1]}`" in first
    rms = res.ok.groupby("variant")["norm_rms_late"].mean().sort_values() * 1e3
    assert any(x.startswith("- **tracking") and f"`{rms.index[0]}` (mean {rp.fmt(rms.iloc[0])} mm)" in x for x in lines)
    winners = next(x for x in lines if x.startswith("- **winner per grid point**"))
    per_point = res.ok.loc[res.ok.groupby("limits")["gap"].idxmin(), "variant"]
    assert f"at {(per_point == per_point.mode()[0]).sum()} of 2 points" in winners
    md = (bounded / "report.md").read_text()
    assert md.index("## Verdict") < md.index("## Study") and first in md


def test_identical_variants_are_named_as_such():
    from types import SimpleNamespace

    from studies.report.verdict import identical_groups

    ok = pd.DataFrame(
        {
            "variant": ["a", "b", "c"] * 2,
            "axis:limits": [0.02] * 3 + [0.04] * 3,
            "ise": [1.0, 1.0, 1.0, 2.0, 2.0, 2.0 + 1e-9],
            "norm_max_late": [3.0, 3.0, 3.0, 4.0, 4.0, 4.0],
        }
    )
    axes = (SimpleNamespace(key="axis:limits"),)
    assert identical_groups(SimpleNamespace(ok=ok, variants=("a", "b", "c"), axes=axes)) == [("a", "b")]
    # a variant whose runs all failed has no ok rows: it is left out, not an error
    assert identical_groups(SimpleNamespace(ok=ok, variants=("a", "b", "c", "failed"), axes=axes)) == [("a", "b")]
