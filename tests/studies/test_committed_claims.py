"""What the committed predictive studies must show (issue "Beyond per-step reduction").

These tests read ``results/`` on purpose: they check that the committed reports hold the claims the
docs (docs/findings.md) make of them (``tests/reduction/test_mpc.py`` re-runs two grid points of the same claims,
and ``benchmarks/mpc_grid.py`` the whole grid).
"""

from pathlib import Path

import numpy as np
import pytest

from studies import report as rp

RESULTS = Path(__file__).resolve().parents[2] / "results"
#: A grid point is judged where the best per-step strategy's tail max ||s|| exceeds this (m).
JUDGED = 1e-3
#: Where row 1 can be kept, both the seed's rule and level 1 of the priority mode hold it on the CTC
#: law; max |s1| is then the CTC's own lag (0.19 mm) and the two agree to a few um (m).
S1_TIE = 5e-6
#: Slack (m) of "no worse" at the points where every strategy tracks within micrometres.
COINCIDE = 1e-6
POINT = ["limits", "trajectory.speed"]


@pytest.fixture(scope="module")
def predictive():
    """Per grid point and variant: the whole-run metrics of ``results/predictive``."""
    res = rp.load_results(RESULTS / "predictive")
    assert len(res.ok) == len(res.runs) == 108
    return res


def _points(res):
    table = res.ok.set_index([*POINT, "variant"]).sort_index()
    per_step = sorted(set(res.ok.loc[res.ok["strategy"] != "mpc", "variant"]))
    assert len(per_step) == 7
    for point in table.index.droplevel("variant").unique():
        at = table.loc[point]
        best = min(per_step, key=lambda v: at.loc[v, "norm_max_late"])
        yield point, at, best


def test_mpc_beats_the_best_per_step_strategy_wherever_saturation_matters(predictive):
    ratios = []
    for point, at, best in _points(predictive):
        mpc, ref = at.loc["mpc"], at.loc[best]
        if ref["norm_max_late"] <= JUDGED:
            for v in ("none", "wls", "qp[backend=daqp]"):  # elsewhere no worse than them
                assert mpc["norm_max_late"] <= at.loc[v, "norm_max_late"] + COINCIDE, (point, v)
            continue
        r = (mpc["norm_max_late"] / ref["norm_max_late"], mpc["norm_rms_late"] / ref["norm_rms_late"])
        assert max(r) <= 0.8, (point, best, r)
        ratios.append(r)
        for v in ("none", "wls", "qp[backend=daqp]"):  # Pareto-dominates in (max s1, max s2)
            assert mpc["s1_max_late"] <= at.loc[v, "s1_max_late"], (point, v)
            assert mpc["s2_max_late"] <= at.loc[v, "s2_max_late"], (point, v)
    assert len(ratios) >= 6
    assert np.median(np.array(ratios), axis=0).max() <= 0.6


def test_priority_mode_keeps_s1_as_the_seed_does_and_s2_below(predictive):
    judged = 0
    for point, at, best in _points(predictive):
        prio, seed = at.loc["mpc[mode=priority]"], at.loc["seed"]
        assert prio["s1_max_late"] <= seed["s1_max_late"] + S1_TIE, point
        if at.loc[best, "norm_max_late"] > JUDGED:
            judged += 1
            assert prio["s2_max_late"] <= 0.9 * seed["s2_max_late"], point
    assert judged >= 6


def test_the_offline_optimum_is_never_worse_and_ranks_the_strategies(predictive):
    ok = predictive.ok
    assert ok["gap"].notna().all()
    assert ok["gap"].min() >= 1 - 1e-9
    assert (ok["bound_ise"] <= ok["ise"] * (1 + 1e-9)).all()
    table = rp.whole_run_table(predictive)
    ranked = [v for v in table.index if v != rp.BOUND_ROW]
    gaps = ok.groupby("variant")["gap"].mean()
    assert ranked[0] == "mpc" and ranked == sorted(gaps.index, key=lambda v: (gaps[v], ranked.index(v)))


@pytest.mark.parametrize("study", ["five_bar", "three_link"])
def test_predictive_strategies_on_the_other_arms(study):
    """``mpc`` lowers the worst tail error of the best per-step strategy on the five-bar and three-link arms."""
    res = rp.load_results(RESULTS / study)
    assert (res.runs["status"] == "ok").all()
    ok = res.ok.set_index(["limits", "variant"]).sort_index()
    per_step = sorted(set(res.ok.loc[res.ok["strategy"] != "mpc", "variant"]))
    for limit in sorted(set(res.ok["limits"])):
        at = ok.loc[limit]
        best = min(per_step, key=lambda v: at.loc[v, "norm_max_late"])
        assert at.loc["mpc", "norm_max_late"] <= 0.8 * at.loc[best, "norm_max_late"], (limit, best)
        assert at.loc["mpc[mode=priority]", "s1_max_late"] <= at.loc["seed", "s1_max_late"] + S1_TIE, limit
