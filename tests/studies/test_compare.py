"""``servoreduce compare``: performance profiles, rankings with ties, the command on committed folders, bad folders."""

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from compare_data import synthetic_folder
from report_tables import md_table

from studies.cli import main
from studies.compare import (
    competition_ranks,
    overall_ranking,
    performance_profile,
    performance_ratios,
    problem_values,
    study_ranking,
)

ROOT = Path(__file__).resolve().parents[2]
INF = np.inf

# ------------------------------------------------------------------ profiles, by hand


def _table(rows):
    index = pd.MultiIndex.from_tuples([("s", f"p{k + 1}") for k in range(len(rows))], names=["study", "point"])
    return pd.DataFrame(rows, index=index, columns=["a", "b", "c"])


def test_performance_profile_of_a_hand_made_table():
    # p1: a best; p2: a and b tie (b above by 1e-12 relative); p3: a failed (NaN); p4: c best
    values = _table([[1.0, 2.0, 4.0], [3.0, 3.0 * (1 + 1e-12), 6.0], [np.nan, 5.0, 10.0], [2.0, 8.0, 1.0]])
    ratios = performance_ratios(values)
    assert ratios.to_numpy().tolist() == [[1, 2, 4], [1, 1, 2], [INF, 1, 2], [2, 8, 1]]
    rho = performance_profile(ratios, [1, 1.5, 2, 4, 8, 1e9])
    #                   tau: 1     1.5   2     4     8     1e9
    assert rho["a"].tolist() == [0.5, 0.5, 0.75, 0.75, 0.75, 0.75]  # p3 never: a did not solve it
    assert rho["b"].tolist() == [0.5, 0.5, 0.75, 0.75, 1.0, 1.0]
    assert rho["c"].tolist() == [0.25, 0.25, 0.75, 1.0, 1.0, 1.0]


def test_ratios_of_zero_scores_of_an_unsolved_problem_and_against_the_bound():
    values = _table([[0.0, 0.0, 1e-6], [np.nan, np.inf, np.nan], [1.5, 3.0, 0.9]])
    assert performance_ratios(values).to_numpy().tolist() == [[1, 1, INF], [INF, INF, INF], [1.5 / 0.9, 3 / 0.9, 1]]
    gap = performance_ratios(values.iloc[[2]], bound=1.0)  # the bound (gap 1) takes part: 0.9 still best
    assert gap.to_numpy().tolist() == [[1.5 / 0.9, 3 / 0.9, 1]]
    gap = performance_ratios(_table([[1.5, 3.0, 1.2]]), bound=1.0)
    assert gap.to_numpy().tolist() == [[1.5, 3.0, 1.2]]  # nobody reaches the bound: the ratio is the gap
    with pytest.raises(ValueError, match=">= 0"):
        performance_ratios(_table([[-1.0, 1.0, 1.0]]))


# ------------------------------------------------------------------ rankings with ties


def _runs(rows):
    """study_runs-like rows from (study, variant, point, status, score)."""
    frame = pd.DataFrame(rows, columns=["study", "variant", "point", "status", "score"])
    return frame.assign(reference=False, bounded=False, gap=np.nan)


def test_ranks_per_study_and_overall_with_ties():
    runs = _runs([
        ("X", "a", "p", "ok", 1.0), ("X", "b", "p", "ok", 1.0 + 1e-12), ("X", "c", "p", "ok", 2.0),
        ("Y", "a", "p", "ok", 3.0), ("Y", "c", "p", "ok", 1.0),
        ("Y", "b", "p", "ok", 0.5), ("Y", "b", "q", "strategy_failed", np.nan),  # best score, but a failed run
        ("Y", "a", "q", "ok", 3.0), ("Y", "c", "q", "ok", 1.0),
    ])  # fmt: skip
    ranks = {s: study_ranking(runs[runs["study"] == s]) for s in ("X", "Y")}
    assert dict(zip(ranks["X"]["variant"], ranks["X"]["rank"])) == {"a": 1, "b": 1, "c": 3}  # 1e-12: a tie
    assert dict(zip(ranks["Y"]["variant"], ranks["Y"]["rank"])) == {"c": 1, "a": 2, "b": 3}  # failed: last
    ratios = performance_ratios(problem_values(runs, "score"))
    overall = overall_ranking(ranks, ratios).set_index("variant")
    assert overall["mean rank"].to_dict() == {"a": 1.5, "b": 2.0, "c": 2.0}
    assert overall["rank"].to_dict() == {"a": 1, "b": 2, "c": 2}  # b and c tie; no rank 3
    assert overall["wins"].to_dict() == {"a": 1, "b": 1, "c": 1}
    # problems: X/p (a, b tie at 1), Y/p (b best: 0.5), Y/q (c best; b failed there)
    assert overall["best on"].to_dict() == pytest.approx({"a": 1 / 3, "b": 2 / 3, "c": 1 / 3})
    assert overall["solved"].to_dict() == pytest.approx({"a": 1.0, "b": 2 / 3, "c": 1.0})


def test_competition_ranks():
    assert competition_ranks([(0, 2.0), (0, 1.0), (0, 2.0 * (1 + 1e-10)), (1, 0.5), (0, np.nan)]) == [2, 1, 2, 5, 4]
    assert competition_ranks([(0, 1.0), (0, 1.0 + 1e-8)]) == [1, 2]  # 1e-8 apart: not a tie


# ------------------------------------------------------------------ the command


def _digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def committed(tmp_path):
    """Copies of results/seed_cases and results/measurement (the committed folders are never written)."""
    out = []
    for name in ("seed_cases", "measurement"):
        shutil.copytree(ROOT / "results" / name, tmp_path / name)
        out.append(tmp_path / name)
    return out


def test_compare_two_committed_folders(committed, tmp_path, capsys):
    before = [_digest(d) for d in committed]
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, committed), "--out", str(out)]) == 0
    assert [_digest(d) for d in committed] == before  # the sources are only read
    assert {p.name for p in out.iterdir()} >= {"compare.md", "compare.html", "explorer.html", "figures"}
    assert (out / "figures" / "profile_score.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "compare.md").read_text()
    assert "## Overall ranking" in md and "[explorer.html](explorer.html)" in md
    # seed_cases ranks by its priority score (s1 RMS), case A is a reference: seed (0.615 mm, case C) before none
    # (2.45, case B); each case a problem of its own, the strategy the variant
    seed = md_table(md.split("### seed_cases")[1], "rank", "score (mm)")
    assert list(seed["variant"]) == ["seed", "none", "A: none"]
    assert list(seed["rank"]) == ["1", "2", "reference"] and list(seed["score (mm)"]) == ["0.615", "2.45", "0.615"]
    assert "Reference variants" in md.split("### seed_cases")[1].split("###")[0]
    # measurement (worst_rms): none over cases A and B (1.9 and 3.62 mm) before seed (case C, 7.77 mm)
    meas = md_table(md.split("### measurement")[1], "rank", "score (mm)")
    assert list(meas["variant"]) == ["none", "seed"] and list(meas["score (mm)"]) == ["2.76", "7.77"]
    overall = md_table(md, "rank", "mean rank").set_index("variant")
    assert list(overall.index) == ["seed", "none"]  # a reference is never ranked
    assert list(overall["rank"]) == ["1 (tie)", "1 (tie)"] and list(overall["mean rank"]) == ["1.5", "1.5"]
    assert "Tie at rank 1: `seed`, `none`." in md
    page = (out / "compare.html").read_text()
    assert '<a href="explorer.html">explorer.html</a>' in page and "data:image/png;base64," in page
    assert "explorer.html" in capsys.readouterr().out


def test_compare_with_a_filter_writes_the_subsets_under_out(committed, tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, committed), "--out", str(out), "--filter", "strategy=seed"]) == 0
    overall = md_table((out / "compare.md").read_text(), "rank", "mean rank")
    assert list(overall["variant"]) == ["seed"] and list(overall["studies"]) == ["2"]
    assert len(list((out / "studies").iterdir())) == 2


def test_synthetic_studies_match_variants_across_studies_and_profile_the_gap(tmp_path):
    synthetic_folder(tmp_path / "alpha", "alpha", (0.02, 0.04), (1.0, 2.0), seeds=3, samples=20)
    synthetic_folder(tmp_path / "beta", "beta", (0.03,), (1.0, 3.0), seeds=1, samples=20, bound=True)
    out = tmp_path / "cmp"
    assert main(["compare", str(tmp_path / "alpha"), str(tmp_path / "beta"), "--out", str(out)]) == 0
    md = (out / "compare.md").read_text()
    overall = md_table(md, "rank", "mean rank").set_index("variant")
    assert list(overall.index) == ["none", "seed", "qp", "wls"]  # amplitude grows with the strategy's position
    assert list(overall["studies"]) == ["2"] * 4 and list(overall["best on"]) == ["100 %", "0 %", "0 %", "0 %"]
    gap = md_table(md.split("## Performance profile: gap to the bound")[1], "variant", "solved")
    gap = gap.apply(lambda c: c.str.strip("*"))
    assert list(gap["solved"]) == ["2/2"] * 4 and (out / "figures" / "profile_gap.png").is_file()
    # the bound is 0.8 times the best ISE: the best variant's gap is 1.25, within tau = 1.5 but not 1.1
    assert gap.set_index("variant").loc["none", ["tau = 1.1", "tau = 1.5"]].tolist() == ["0 %", "100 %"]


# ------------------------------------------------------------------ bad folders


def _error(capsys, *argv):
    code = main(["compare", *map(str, argv)])
    err = capsys.readouterr().err.strip()
    return code, err


def test_bad_folders_exit_2_naming_the_file(committed, tmp_path, capsys):
    good = committed[0]
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = _error(capsys, good, empty, "--out", tmp_path / "o1")
    assert code == 2 and len(err.splitlines()) == 1 and str(empty) in err and "runs.parquet" in err
    code, err = _error(capsys, good, tmp_path / "nowhere", "--out", tmp_path / "o2")
    assert code == 2 and "nowhere" in err and "not a folder" in err
    for name, junk in (("runs.parquet", b"not parquet"), ("manifest.json", b"[1, 2]"), ("bound.parquet", b"PAR1")):
        bad = tmp_path / f"bad_{name}"
        shutil.copytree(committed[1], bad)
        (bad / name).write_bytes(junk)
        code, err = _error(capsys, good, bad, "--out", tmp_path / f"o_{name}")
        assert code == 2 and len(err.splitlines()) == 1 and str(bad / name) in err, err
        assert not (tmp_path / f"o_{name}" / "compare.md").exists()
    code, err = _error(capsys, good, "--out", good / "inside")
    assert code == 2 and "inside the compared folder" in err and not (good / "inside").exists()
    code, err = _error(capsys, good, good, "--out", tmp_path / "o3")
    assert code == 2 and "given twice" in err
    code, err = _error(capsys, good, "--out", tmp_path / "o4", "--filter", "nosuch=1")
    assert code == 2 and "nosuch" in err and str(good / "runs.parquet") in err
