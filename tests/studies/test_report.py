"""Comparison reports: built from stored results alone, traceable tables, self-contained HTML, a real browser."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from report_tables import md_table, num, score_column

from studies import report as rp
from studies.cli import main

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ building from stored files


def test_run_writes_report_html_md_and_figures(small):
    for name in ("report.html", "report.md"):
        assert (small / name).stat().st_size > 1000
    figs = {p.name for p in (small / "figures").glob("*.png")}
    assert {"metrics_vs_limits.png", "metrics_vs_trajectory_speed.png", "heatmap_s1_rms.png", "heatmap_s2_rms.png",
            "pareto.png", "time_histories.png"} <= figs  # fmt: skip
    md = (small / "report.md").read_text()
    for f in figs:  # every figure is linked, and only existing ones
        assert f"(figures/{f})" in md
    assert set(re.findall(r"\(figures/([^)]+)\)", md)) <= figs
    for heading in ("## Study", "## Comparison of strategies", "## Metrics against the swept axes", "## Heat maps",
                    "## Tracking error against utilisation", "## Time histories", "## Failed runs"):  # fmt: skip
        assert heading in md
    assert "16 runs: 14 ok, 2 failed (2 strategy_failed)" in md
    assert "A small sweep for the report tests" in md and "git commit" in md and "[axes.product]" in md


def test_variants_axes_and_failed_runs_are_reported(small):
    md = (small / "report.md").read_text()
    variants = md_table(md, "variant", "strategy")
    assert list(variants["variant"]) == ["none", "seed", "wls[form=redistributed]", "fragile"]
    axes = md_table(md, "axis")
    assert list(axes["axis"]) == ["limits", "trajectory.speed"] and list(axes["values"]) == ["0.03, 0.05", "2, 3"]
    failed = md_table(md, "run_id")
    runs = pd.read_parquet(small / "runs.parquet")
    bad = runs[runs["status"] != "ok"]
    assert sorted(failed["run_id"]) == sorted(bad["run_id"]) and len(bad) == 2
    assert set(failed["variant"]) == {"fragile"} and set(failed["status"]) == {"strategy_failed"}
    assert all("gave up at a tight limit" in m for m in failed["message"])
    assert set(failed["limits"]) == {"0.03"}
    # the note of what is missing names the variant and the grid points
    note = next(x for x in md.splitlines() if x.startswith("- fragile:"))
    assert "2 of 4 runs failed" in note and "limits=0.03, trajectory.speed=2; limits=0.03, trajectory.speed=3" in note


def test_every_table_value_traces_to_runs_parquet(small):
    """Recompute the comparison table from runs.parquet with pandas alone and compare with report.md."""
    runs = pd.read_parquet(small / "runs.parquet")
    table = md_table((small / "report.md").read_text(), "variant", "rank").set_index("variant")
    score = score_column(table)
    assert score == "score: worst row's s_j RMS (mm)"
    select = {
        "none": runs["strategy"] == "none",
        "seed": runs["strategy"] == "seed",
        "wls[form=redistributed]": runs["strategy"] == "wls",
        "fragile": runs["strategy"] == "fragile",
    }
    checks = {  # column of the report -> (runs.parquet column, scale, aggregate)
        "s1 RMS (mm)": ("s1_rms", 1e3, "mean"),
        "s2 RMS (mm)": ("s2_rms", 1e3, "mean"),
        "s2 max (mm) worst": ("s2_max_late", 1e3, "max"),
        "s1 max (mm) mean": ("s1_max_late", 1e3, "mean"),
        "u1 time at limit (%)": ("u1_saturated_fraction", 100, "mean"),
        "u2 mean |u|/U (%)": ("u2_mean_utilisation", 100, "mean"),
        "u1 clipped (N m s)": ("u1_clipped", 1, "mean"),
    }
    scores = {}
    for variant, mask in select.items():
        mine = runs[mask]
        ok = mine[mine["status"] == "ok"]
        assert table.loc[variant, "runs (ok/failed)"] == f"{len(ok)}/{len(mine) - len(ok)}"
        for col, (src, scale, agg) in checks.items():
            expected = getattr(ok[src] * scale, agg)()
            assert num(table.loc[variant, col]) == pytest.approx(expected, rel=5e-3, abs=1e-12), (variant, col)
        scores[variant] = 1e3 * ok[["s1_rms", "s2_rms"]].max(axis=1).mean()  # the default score: worst row
        assert num(table.loc[variant, score]) == pytest.approx(scores[variant], rel=5e-3)
    # the best (lowest) value of a column among the variants without failed runs is bold, and only it
    complete = table[table["runs (ok/failed)"].str.endswith("/0")]
    assert len(complete) == 3
    for col in ("s1 RMS (mm)", "s2 max (mm) worst", score):
        values = complete[col].map(num)
        bold = set(table.index[table[col].str.startswith("**")])
        assert bold == set(values.index[values == values.min()]), col
    # rank: by score among the complete variants, the one with failed runs last (though its score is lowest)
    ranks = table["rank"].astype(int)
    assert ranks["fragile"] == len(table) and scores["fragile"] < min(scores[v] for v in complete.index)
    by_score = sorted(complete.index, key=lambda v: scores[v])
    assert [ranks[v] for v in by_score] == [1, 2, 3]


def test_report_command_rebuilds_from_stored_files_without_running(seed_study, tmp_path, monkeypatch, capsys):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "metrics_vs_gone.png").write_bytes(b"stale")  # a figure of an older report
    (tmp_path / "figures" / "mine.png").write_bytes(b"not the report's")

    def forbidden(*a, **k):
        raise AssertionError("the report must not run anything")

    monkeypatch.setattr("studies.runner.execute", forbidden)
    monkeypatch.setattr("studies.runner.simulate", forbidden)
    monkeypatch.setattr("reduction.simulate", forbidden)
    assert main(["report", str(tmp_path)]) == 0
    assert "report.html" in capsys.readouterr().out
    md = (tmp_path / "report.md").read_text()
    table = md_table(md, "variant", "rank")
    assert list(table["variant"][-1:]) == ["A: none"] and set(table["variant"]) == {"A: none", "B: none", "C: seed"}
    assert table.set_index("variant").loc["A: none", "rank"] == "reference"
    assert "The runs the spec's [report] show selects (A, B, C)." in md
    assert (tmp_path / "figures" / "time_histories.png").stat().st_size > 10_000
    assert not (tmp_path / "figures" / "metrics_vs_gone.png").exists()
    assert (tmp_path / "figures" / "mine.png").exists()


def test_report_of_a_folder_without_runs_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no runs.parquet" in err and str(tmp_path) in err
    assert not (tmp_path / "report.html").exists()


NOTEBOOK = """
import sys
import matplotlib

matplotlib.use("svg")  # a notebook's or a user's backend, not Agg
import studies, studies.cli, studies.study
from studies.report import build_report

build_report(sys.argv[1])
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
"""


def test_the_report_leaves_matplotlib_backend_alone_and_writes_the_same_figures(seed_study, tmp_path):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    subprocess.run([sys.executable, "-c", NOTEBOOK, str(tmp_path)], check=True, cwd=ROOT)
    for f in ("time_histories.png", "pareto.png"):
        assert (tmp_path / "figures" / f).read_bytes() == (seed_study / "figures" / f).read_bytes()
    assert (tmp_path / "report.md").read_text() == (seed_study / "report.md").read_text()


def test_a_report_built_without_the_time_series_keeps_the_committed_figure(seed_study, tmp_path):
    """The results policy: timeseries.parquet is not committed; the report builds from what is, as it was."""
    for name in ("runs.parquet", "manifest.json"):
        shutil.copy(seed_study / name, tmp_path / name)
    shutil.copytree(seed_study / "figures", tmp_path / "figures")
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "figures/time_histories.png" in md
    assert md == (seed_study / "report.md").read_text()  # the same text as drawn: a fresh clone rebuilds it as is
    assert (tmp_path / "figures" / "time_histories.png").read_bytes() == (
        seed_study / "figures" / "time_histories.png"
    ).read_bytes()
    assert rp.comparison_markdown(rp.load_results(tmp_path)) in md


@pytest.mark.parametrize("study", sorted(p.parent.name for p in (ROOT / "results").glob("*/runs.parquet")))
def test_committed_reports_match_their_stored_results(study):
    """Each bundled study's committed report.md holds the comparison table its runs.parquet gives now."""
    folder = ROOT / "results" / study
    res = rp.load_results(folder)
    table = rp.comparison_markdown(res)
    assert table in (folder / "report.md").read_text(), (
        f"results/{study}/report.md is stale: run `servoreduce report results/{study}`"
    )


def test_a_reference_case_is_shown_but_never_ranked(seed_study):
    """seed_cases declares case A (no limit) a reference: B and C are ranked, A is listed last."""
    res = rp.load_results(seed_study)
    assert res.reference == ("A: none",) and res.baseline == "B: none"
    table = rp.comparison_table(res)
    assert list(table.index)[-1] == "A: none" and np.isnan(table.loc["A: none", "rank"])
    assert sorted(table["rank"].dropna().astype(int)) == [1, 2]
    best = rp.best_cells(table, [rp.SCORE])
    assert "A: none" not in best[rp.SCORE]
    md = md_table((seed_study / "report.md").read_text(), "variant", "rank")
    assert md.set_index("variant").loc["A: none", "rank"] == "reference"
    verdict = "\n".join(rp.verdict(res))
    assert "`A: none` (" not in verdict
