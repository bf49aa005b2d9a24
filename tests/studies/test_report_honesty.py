"""Honest numbers and words (issue 24): what a report says must be what its numbers can say.

Lags at the search window's edge are shown as beyond it; ties are named as ties; the verdict keeps case
labels; two tables that rank differently say why; filtered runs are counted as filtered; margins inside
the repetition spread and saturated studies are flagged; the headline comes first and the comparison
before the provenance.  Synthetic results folders, and copies of the committed ones where the issue
found the faults (results/ is only read).
"""

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from studies import report as rp
from studies.cli import main
from studies.filters import copy_folder, filter_folder
from studies.metrics import LAG_WINDOW, path_metrics
from studies.report.build import assemble
from studies.report.content import study_summary
from studies.report.values import same, tie_text, tie_values, ties_first
from studies.report.whole_run import LAG_HEADER, display, lag_note

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
BASE = {"s1_rms": 4e-3, "s2_rms": 5e-3, "norm_rms_late": 6e-3, "norm_max_late": 2e-2, "u_tv": 0.3, "ise": 3e-6}


def _write(folder, rows, manifest=None):
    """A results folder of ``rows`` (dicts of runs.parquet columns) and an optional manifest; its StudyResults."""
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_parquet(folder / "runs.parquet")
    if manifest is not None:
        (folder / "manifest.json").write_text(json.dumps(manifest))
    return rp.load_results(folder)


def _run(strategy, limit, factor=1.0, **extra):
    values = {k: v * factor for k, v in BASE.items()}
    return {"run_id": f"{strategy}-{limit}-{extra.get('measurement.seed', 0)}", "strategy": strategy, "status": "ok",
            "limits": limit, **values, **extra}  # fmt: skip


# --- lags at the edge of the search window -------------------------------------------------------------------------

H = 0.002
T = np.arange(0, 6.0 + H / 2, H)


def _line(t, v=0.05):
    t = np.atleast_1d(t)
    return np.stack([v * t, np.zeros_like(t)], axis=1)


@pytest.mark.parametrize("ahead", [0.5, 1.5])
def test_a_new_run_flags_a_lag_beyond_the_window_and_keeps_measured_lags(ahead):
    """The point runs ``ahead`` s ahead of the path until 4 s, then on it: within the 1 s window at 0.5 s."""
    p = np.where((T < 4.0)[:, None], _line(T + ahead), _line(T))
    res = SimpleNamespace(t=T, servo_error=p - _line(T), u=np.zeros((T.size, 2)), upper=np.ones(2))
    m = path_metrics(res, _line)
    late, early = T >= 2.0, (T >= 2.0) & (T < 4.0)
    if ahead < LAG_WINDOW[1]:
        assert m["lag_edge_late"] == 0
        assert m["lag_max_late"] == pytest.approx(-ahead, abs=1e-9)
        assert m["lag_mean_late"] == pytest.approx(-ahead * early.sum() / late.sum(), abs=1e-9)
    else:  # the nearest point is the window's edge until 4 s: no lag measured there, the edge is a bound
        assert m["lag_edge_late"] == early.sum()
        assert m["lag_max_late"] == pytest.approx(-LAG_WINDOW[1], abs=1e-9)
        assert m["lag_mean_late"] == pytest.approx(0.0, abs=1e-9)  # over the samples on the path
    runs = pd.DataFrame([{"lag_max_late": m["lag_max_late"], "lag_edge_late": m["lag_edge_late"], "h": H}])
    assert rp.lag_edge_runs(runs).tolist() == [ahead > LAG_WINDOW[1]]


def test_a_point_ahead_of_the_paths_end_has_no_measured_lag():
    """0.5 s ahead all along: inside the window, but past the run's end in its last half second."""
    res = SimpleNamespace(t=T, servo_error=_line(T + 0.5) - _line(T), u=np.zeros((T.size, 2)), upper=np.ones(2))
    m = path_metrics(res, _line)
    cut = (T > 5.5 - H / 2) & (T < T[-1])  # the nearest point is the path's end; the last sample has nothing ahead
    assert m["lag_edge_late"] == cut.sum()
    assert m["lag_max_late"] == pytest.approx(-0.5, abs=1e-6)  # t = 5.5: the end is exactly 0.5 s ahead


def _lag_study(folder, lags, edges=None):
    rows = []
    for k, (strategy, lag) in enumerate(lags.items()):
        extra = {"lag_edge_late": edges[strategy]} if edges else {}
        rows.append(_run(strategy, 0.04, 1 + k / 10, lag_max_late=lag, contour_max_late=0.01, h=H, **extra))
    return _write(folder, rows)


def test_a_stored_lag_at_the_window_edge_is_shown_beyond_it_and_a_measured_one_as_it_is(tmp_path):
    edge = -LAG_WINDOW[1] * (1 + 1e-12)  # as stored: the edge within rounding
    res = _lag_study(tmp_path, {"none": edge, "seed": -0.9, "wls": LAG_WINDOW[0], "qp": 0.158})
    cells = display(rp.whole_run_table(res)).set_index("variant")[LAG_HEADER]
    assert cells.to_dict() == {"none": "beyond -1000", "seed": "-900", "wls": "beyond +2000", "qp": "158"}
    note = lag_note(res)
    assert note.startswith("Lag: in 2 of 4 ok runs (none 1 of 1, wls 1 of 1)") and "not measured" in note
    assert lag_note(_lag_study(tmp_path / "inside", {"none": -0.9, "seed": 0.5})) is None


def test_a_run_counting_edge_samples_is_beyond_even_where_its_worst_lag_is_measured(tmp_path):
    res = _lag_study(tmp_path, {"none": 0.3, "seed": 0.2}, edges={"none": 5, "seed": 0})
    cells = display(rp.whole_run_table(res)).set_index("variant")[LAG_HEADER]
    assert cells.to_dict() == {"none": "beyond the window", "seed": "200"}


def test_the_committed_predictive_report_shows_no_edge_value_as_a_lag(tmp_path):
    src = copy_folder(RESULTS / "predictive", tmp_path / "predictive")
    res = rp.load_results(src)
    cells = display(rp.whole_run_table(res)).set_index("variant")[LAG_HEADER]
    beyond = cells[cells.str.startswith("beyond")]
    assert len(beyond) == 7 and (beyond == "beyond -1000").all()
    assert not cells.isin(["-1e+03", "2e+03"]).any()  # the window's edges never read as measurements
    assert set(cells.drop(beyond.index).drop(rp.BOUND_ROW)) == {"158", "240"}
    assert lag_note(res).startswith("Lag: in ")


# --- ties -------------------------------------------------------------------------------------------------------------


def test_values_within_a_relative_1e9_tie_though_their_digits_differ():
    a, b = 1.1849999999, 1.1850000001  # shown as 1.18 and 1.19
    assert same(a, b) and not same(1.18, 1.19) and not same(np.nan, np.nan)
    assert ties_first(pd.Series({"x": b, "y": a, "z": 1.2})) == ["x", "y"]
    assert tie_values(pd.Series({"x": b, "y": a, "z": 1.2})).tolist() == [1.18, 1.18, 1.2]
    assert tie_text(["lex", "qp", "wls", "mpc", "sns"]) == "tie: lex, qp, wls, ... (5)"
    assert tie_text(["qp", "wls"]) == "tie: qp, wls (2)" and tie_text(["qp"]) == "qp"


def test_a_tie_across_a_rounding_boundary_shares_every_rank(tmp_path):
    rows = [_run("none", 0.04, 2.0), _run("seed", 0.04, 1.0), _run("wls", 0.04, 1.0)]
    rows[1]["s1_rms"], rows[2]["s1_rms"] = 1.1849999999e-3, 1.1850000001e-3
    rows[1]["s2_rms"] = rows[2]["s2_rms"] = 1e-3
    res = _write(tmp_path, rows)
    table = rp.comparison_table(res)
    headers = [rp.SCORE] + [c.header for c in rp.table_columns(res.runs)]
    assert table["rank"].to_dict() == {"seed": 1, "wls": 1, "none": 3}
    assert rp.best_cells(table, headers)["s1 RMS (mm)"] == {"seed", "wls"}
    line = next(x for x in rp.verdict(res) if x.startswith("- **servo row s1"))
    assert "`seed`, `wls` tie" in line, line


def test_a_nine_way_tie_in_the_gap_table_is_named_a_tie(tmp_path):
    names = ["none", "seed", "row-drop", "wls", "lex", "sns", "mpc", "ls", "dls"]
    rows = []
    for limit in (0.02, 0.06):
        for k, s in enumerate(names):
            gap = 1.81 if limit == 0.06 else 1.5 + k / 10
            rows.append(_run(s, limit, 1 + k / 10, gap=gap, bound_ise=1e-6, grid_key=str(limit)))
    res = _write(tmp_path, rows)
    best = rp.gap_grid_table(res)["best"]
    order = [v for v in res.variants]
    assert best.iloc[1] == f"tie: {', '.join(order[:3])}, ... (9)" and best.iloc[0] == "none"
    frame, marked = rp.gap_display(rp.gap_grid_table(res), bold=False)
    assert sorted(c for k, c in marked if k == 1) == sorted(names) and [c for k, c in marked if k == 0] == ["none"]


# --- the verdict's names, the two rankings, the filter ----------------------------------------------------------------


@pytest.fixture
def seed_copy(tmp_path):
    """A copy of the committed seed cases (A the unconstrained reference, B clipping, C seed's reduction)."""
    return copy_folder(RESULTS / "seed_cases", tmp_path / "seed_cases")


def test_the_seed_cases_verdict_names_the_labelled_variants(seed_copy):
    lines = rp.verdict(rp.load_results(seed_copy))
    assert lines and all("`B: none`" in x and "`C: seed`" in x for x in lines if x.startswith("- **"))
    assert not any("`none`" in x or "`seed`" in x for x in lines), lines
    assert not any("judged over" in x for x in lines)


def test_strategies_run_in_several_cases_are_pooled_and_the_verdict_says_so(tmp_path):
    rows = [_run(s, 0.04, f * g, label=lab) for lab, g in (("P", 1), ("Q", 2)) for s, f in (("none", 2), ("qp", 1))]
    for r in rows:
        r["run_id"] += r["label"]
    lines = rp.verdict(_write(tmp_path, rows))
    assert any(x.startswith("- **tracking") and "`qp` (mean" in x for x in lines), lines
    pooled = "- strategies are named without a case label: each is judged over the 2 cases it runs in (P, Q)"
    assert any(x.startswith(pooled) for x in lines), lines


def test_two_tables_that_rank_differently_say_why(seed_copy):
    rep = assemble(seed_copy)
    doc = rp.document(rep)
    whole = next(s for s in doc.sections if s.id == "whole")
    contrast = [n for n in whole.notes if n.startswith("This table and the comparison table rank by different")]
    assert len(contrast) == 1, whole.notes
    assert "score: s_j RMS in priority order (mm)" in contrast[0] and "mean ‖s‖ RMS after the transient" in contrast[0]
    assert "`C: seed` before `B: none` there, after it here" in contrast[0]
    same_order = rp.comparison_table(rep.res)
    assert rp.rank_contrast(same_order, same_order.assign(rank=same_order["rank"].astype(str)), "a", "b") is None


def test_filtered_runs_are_counted_as_filtered_not_as_missing(seed_copy, tmp_path):
    out = filter_folder(seed_copy, tmp_path / "filtered", ["label=B,C"])
    summary = study_summary(rp.load_results(out))
    assert "1 run is outside the filter (--filter label=B,C); the 2 it selects are all here." in summary
    assert "not stored" not in summary
    runs = pd.read_parquet(out / "runs.parquet")
    runs[runs["label"] == "B"].to_parquet(out / "runs.parquet")  # one selected run lost as well
    summary = study_summary(rp.load_results(out))
    assert "1 run is outside the filter" in summary and "1 of the 2 it selects are not stored" in summary
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["report_filters"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert "2 are not stored (an interrupted sweep?)" in study_summary(rp.load_results(out))


# --- noise and saturation ---------------------------------------------------------------------------------------------


def _repeated(folder, gap, sat=0.3):
    """``none`` and ``qp`` over 4 noise seeds at 2 limits; ``qp``'s score ``gap`` (relative) below ``none``'s."""
    rng = np.random.default_rng(3)
    rows = []
    for limit in (0.02, 0.04):
        for seed in range(4):
            for s, f in (("none", 1.0), ("qp", 1.0 - gap)):
                noise = 1 + 0.05 * rng.standard_normal()
                rows.append(_run(s, limit, f * noise, **{"measurement.seed": seed, "u1_saturated_fraction": sat,
                                                           "u2_saturated_fraction": 0.1}))  # fmt: skip
    return _write(folder, rows, {"spec": {"repeat": 4}})


@pytest.mark.parametrize("gap", [0.01, 0.5])
def test_a_margin_inside_the_repetition_spread_is_flagged(tmp_path, gap):
    res = _repeated(tmp_path, gap)
    table = rp.comparison_table(res)
    spread = rp.tables.repetition_spread(res, table, rp.table_columns(res.runs))
    warned = rp.spread_warnings(table, spread)
    lines = [x for x in rp.verdict(res) if x.startswith("- **") and "mean" in x]
    inside = [x for x in lines if "inside the repetition spread" in x]
    if gap < 0.05:
        assert len(warned) == 1 and warned[0].startswith("Margins inside the noise: the scores of `qp`")
        assert inside, lines
    else:
        assert warned == [] and inside == []


@pytest.mark.parametrize("sat", [0.63, 0.3])
def test_a_study_saturated_in_every_variant_is_flagged(tmp_path, sat):
    res = _repeated(tmp_path, 0.5, sat)
    warned = rp.saturation_warnings(res, rp.comparison_table(res))
    assert warned == (["Saturation dominates: u1 is at its limit 63 % of the time in every ranked variant "
                       "(above 50 %): the strategies are compared where the actuator can do little, and their "
                       "margins say little about them elsewhere."] if sat > 0.5 else [])  # fmt: skip


def test_a_saturated_case_of_a_labelled_study_is_flagged_alone(tmp_path):
    """The committed robustness study: under 1 um noise u1 is at its limit most of the time, elsewhere not."""
    res = rp.load_results(copy_folder(RESULTS / "robustness", tmp_path / "robustness"))
    warned = rp.saturation_warnings(res, rp.comparison_table(res))
    assert len(warned) == 1 and warned[0].startswith("Saturation dominates: in case noise 1 um, u1 is at its limit 6")


# --- layout -----------------------------------------------------------------------------------------------------------


def test_the_headline_comes_first_then_the_comparison_and_the_provenance_late(seed_copy, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(seed_copy), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    body = md.split("\n\n")
    assert body[1].startswith("**In one line:** `C: seed` ranks first of 2 by the score")
    assert "the whole-run table, by the mean ‖s‖ RMS after the transient (mm), ranks `B: none` first" in body[1]
    assert md.index('id="comparison"') < md.index('id="verdict"') < md.index('id="study"')
    assert md.index('id="failed"') < md.index('id="provenance"') < md.index('id="runs"')
    page = (out / "report.html").read_text()
    assert page.index("In one line:") < page.index('id="comparison"') < page.index('id="provenance"')
    shutil.rmtree(out)
