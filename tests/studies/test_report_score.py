"""The comparison table's score, per-metric ranks, repetition spread, split Markdown tables and sorting."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from report_tables import md_table, num, score_column

import studies.report as rp
from studies.cli import main
from studies.report.figures import repetition_band
from studies.report.markdown import MAX_WIDTH
from studies.report.markdown import md_table as render_md_table

ROOT = Path(__file__).resolve().parents[2]


def _copy(src, dst):
    for name in ("runs.parquet", "timeseries.parquet", "manifest.json"):
        if (src / name).exists():
            shutil.copy(src / name, dst / name)
    return dst


def _ranked(md):
    table = md_table(md, "variant", "rank").set_index("variant")
    return table[table["rank"] != "reference"], score_column(table)


@pytest.mark.parametrize(
    ("score", "expected"),
    [
        ("priority", lambda r: r["s1_rms"]),
        ("worst_rms", lambda r: r[["s1_rms", "s2_rms"]].max(axis=1)),
        ("mean_rms", lambda r: r[["s1_rms", "s2_rms"]].mean(axis=1)),
    ],
)
def test_each_score_ranks_as_its_formula_says(seed_study, tmp_path, score, expected):
    """seed_cases declares score = priority (C: seed first); --score changes the ranking of the same runs."""
    _copy(seed_study, tmp_path)
    args = ["report", str(tmp_path)] + (["--score", score] if score != "priority" else [])
    assert main(args) == 0
    table, header = _ranked((tmp_path / "report.md").read_text())
    runs = pd.read_parquet(tmp_path / "runs.parquet").set_index("label")
    want = 1e3 * expected(runs)
    for label, v in (("B", "B: none"), ("C", "C: seed")):
        assert num(table.loc[v, header]) == pytest.approx(want[label], rel=5e-3)
    order = sorted(["B: none", "C: seed"], key=lambda v: num(table.loc[v, header]))
    assert [table.loc[v, "rank"] for v in order] == ["1", "2"]
    assert (order[0] == "C: seed") == (score == "priority")  # only the priority score puts the seed's method first
    assert f"Score ({score}, " in (tmp_path / "report.md").read_text()


def test_a_weighted_score_needs_one_weight_per_row(seed_study, tmp_path):
    _copy(seed_study, tmp_path)
    runs = pd.read_parquet(tmp_path / "runs.parquet").set_index("label")
    res = rp.load_results(tmp_path)
    weighted = rp.score.Score("weighted", (1.0, 0.25))
    table = rp.comparison_table(type(res)(**{**res.__dict__, "score": weighted}))
    want = 1e3 * (runs.loc["C", "s1_rms"] + 0.25 * runs.loc["C", "s2_rms"])
    assert table.loc["C: seed", rp.SCORE] == pytest.approx(want, rel=1e-12)
    bad = type(res)(**{**res.__dict__, "score": rp.score.Score("weighted", (1.0, 1.0, 1.0))})
    with pytest.raises(rp.score.SpecError, match="report.weights: expected 2 weights"):
        rp.comparison_table(bad)


def test_score_fields_are_validated_before_anything_runs(capsys):
    spec = str(ROOT / "studies" / "seed_cases.toml")
    assert main(["validate", spec, "--set", "report.score=best"]) == 2
    assert "report.score" in capsys.readouterr().err
    assert main(["validate", spec, "--set", "report.score=weighted"]) == 2
    assert "weights" in capsys.readouterr().err
    assert main(["validate", spec, "--set", "report.score=weighted", "--set", "report.weights=[1.0, nan]"]) == 2
    assert main(["validate", spec, "--set", "report.score=weighted", "--set", "report.weights=[1.0, 0.5]"]) == 0


def test_metric_ranks_place_each_variant_on_each_column(small):
    """The 'Rank on each metric' table, recomputed from the comparison table's displayed values."""
    md = (small / "report.md").read_text()
    comparison = md_table(md, "variant", "runs (ok/failed)").set_index("variant")
    ranks = md_table(md.split("### Rank on each metric")[1], "variant", "rank").set_index("variant")
    assert set(ranks.index) == set(comparison.index)  # no reference in this study: every variant ranked
    for col in ("s1 RMS (mm)", "s2 max (mm) worst", "u1 time at limit (%)"):
        values = comparison[col].map(num)
        want = values.map(lambda x: 1 + int((values < x).sum()))
        assert ranks[col].astype(int).to_dict() == want.to_dict(), col
    assert (ranks["rank"] == comparison["rank"]).all()


def test_repetition_spread_is_the_mean_over_points_of_the_sd_over_seeds():
    """Recomputed from the committed robustness study's runs.parquet with pandas alone."""
    folder = ROOT / "results" / "robustness"
    res = rp.load_results(folder)
    assert res.repeat_key == "measurement.seed"
    table = rp.comparison_table(res)
    spread = rp.tables.repetition_spread(res, table, rp.table_columns(res.runs))
    runs = pd.read_parquet(folder / "runs.parquet")
    v = "noise 1 um: mpc"
    noisy = runs[(res.runs["variant"] == v) & (runs["status"] == "ok")]
    assert len(noisy) == 3 and noisy["measurement.seed"].nunique() == 3
    assert spread.loc[v, "s2 RMS (mm)"] == pytest.approx(1e3 * noisy["s2_rms"].std(ddof=1), rel=1e-12)
    assert np.isnan(spread.loc[res.runs.loc[runs["label"] == "nominal", "variant"].iloc[0], "s2 RMS (mm)"])
    md = (folder / "report.md").read_text()
    assert "± the repetition spread" in md
    cell = md_table(md, "variant", "runs (ok/failed)").set_index("variant").loc[v, "s2 RMS (mm)"]
    assert cell.split(" ± ")[1] == rp.values.fmt(1e3 * noisy["s2_rms"].std(ddof=1))


def test_repetition_band_spans_the_per_seed_means():
    runs = pd.DataFrame({"x": [1, 1, 1, 1, 2, 2, 2, 2], "seed": [0, 0, 1, 1, 0, 0, 1, 1]})
    vals = pd.Series([1.0, 3.0, 5.0, 7.0, 2.0, 2.0, 0.0, 4.0])
    lo, hi = repetition_band(vals, runs, "x", "seed", pd.Index([1, 2]))
    assert lo.tolist() == [2.0, 2.0] and hi.tolist() == [6.0, 2.0]
    assert repetition_band(vals, runs, "x", None, pd.Index([1, 2])) is None


def test_wide_markdown_tables_are_split_to_fit_a_page(small):
    cols = {f"column {k:02d}": ["x" * 9] * 2 for k in range(12)}
    frame = pd.DataFrame({"variant": ["a", "bb"], "rank": ["1", "2"], **cols})
    text = render_md_table(frame, keep=2)
    lines = [x for x in text.splitlines() if x.startswith("|")]
    assert max(map(len, lines)) <= MAX_WIDTH and text.count("| variant") == 2
    back = md_table(text, "variant")
    assert list(back.columns) == list(frame.columns) and (back.to_numpy() == frame.to_numpy()).all()
    md = (small / "report.md").read_text()
    tables = md.split("## Comparison of strategies")[1].split("## Metrics against")[0]  # comparison, ranks, whole runs
    assert tables.count("| variant") >= 4
    for line in tables.splitlines():
        assert not line.startswith("|") or len(line) <= MAX_WIDTH, line


def test_pareto_labels_do_not_overlap(variants_study):
    """Nine variants, several at one point: every label box (as Agg draws it) is clear of the others."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Annotation

    from studies.report.tradeoff import trade_off_drawing

    fig, pts = trade_off_drawing(rp.load_results(variants_study))
    renderer = FigureCanvasAgg(fig).get_renderer()
    ax = fig.axes[1]
    labels = [a for a in ax.texts if isinstance(a, Annotation)]
    names = [n for a in labels for n in a.get_text().split("\n")]
    assert sorted(names) == sorted(pts.dropna().index) and len(labels) < len(names)  # coinciding points share one
    boxes = [a.get_window_extent(renderer) for a in labels]
    frame = ax.get_window_extent(renderer)
    for i, b in enumerate(boxes):
        assert frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1, labels[i].get_text()
        for c in boxes[i + 1 :]:
            assert not b.overlaps(c), (labels[i].get_text(), b, c)
