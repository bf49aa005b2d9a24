"""What the committed spatial studies must show (docs/systems.md, "The spatial studies"; the README).

Like ``test_committed_claims.py`` these tests read ``results/`` on purpose: the README and the docs
state these findings, so they are asserted on the stored runs.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies import report as rp

RESULTS = Path(__file__).resolve().parents[2] / "results"
STUDIES = ("delta", "spatial_arm")


@pytest.fixture(scope="module", params=STUDIES)
def study(request):
    res = rp.load_results(RESULTS / request.param)
    assert len(res.runs) == 72
    return request.param, res


def _points(ok):
    return ok.groupby(["trajectory.cycle_time", "limits"])


def _saturated(g):
    none = g[g["strategy"] == "none"]
    return (none[[c for c in none.columns if c.endswith("_clip_steps")]].to_numpy() > 0).any()


def test_without_limits_the_slowest_cycle_meets_the_seed_standard(study):
    _, res = study
    free = res.ok[~np.isfinite(res.ok["limits"])]
    slow = free[free["trajectory.cycle_time"] == free["trajectory.cycle_time"].max()]
    assert len(slow) == 8  # every strategy ran
    assert slow["norm_max_late"].max() <= 2e-4  # measured: 0.13 mm on the Delta in 3 s


def test_where_nothing_saturates_every_strategy_is_plain_ctc(study):
    _, res = study
    unsaturated = 0
    for _, g in _points(res.ok):
        if _saturated(g):
            continue
        unsaturated += 1
        ref = g.loc[g["strategy"] == "none", "norm_max_late"].iloc[0]
        np.testing.assert_allclose(g["norm_max_late"], ref, rtol=0, atol=1e-10)  # m; lex, sns: the Python loop
    assert unsaturated >= 4  # the unlimited column and the slow cycle at least


def test_mpc_leads_every_per_step_strategy_where_torques_saturate(study):
    _, res = study
    saturated = 0
    for point, g in _points(res.ok):
        if not _saturated(g):
            continue
        saturated += 1
        tail = g.groupby("variant")["norm_max_late"].mean()
        gap = g.groupby("variant")["gap"].mean()
        mpc = next(v for v in tail.index if v.startswith("mpc"))
        per_step = [v for v in tail.index if not v.startswith("mpc")]
        assert tail[mpc] <= 0.5 * tail[per_step].min(), point  # measured on the Delta: 0.18-0.24
        assert gap[mpc] <= 0.5 * gap[per_step].min(), point
    assert saturated >= 2


def test_the_bound_is_never_worse_and_absent_without_limits(study):
    name, res = study
    bound = pd.read_parquet(RESULTS / name / "bound.parquet")
    unlimited = ~np.isfinite(bound["limits"])
    assert (bound.loc[unlimited, "status"] == "unlimited").all() and unlimited.sum() == 3
    assert bound.loc[~unlimited, "ise_bound"].notna().all()
    gaps = res.ok["gap"].dropna()
    assert len(gaps) and gaps.min() >= 1 - 1e-8  # the arm's bound stalls at its start where nothing saturates
    assert res.ok.loc[~np.isfinite(res.ok["limits"]), "gap"].isna().all()


def test_the_failed_runs_are_newton_failures_of_per_step_strategies_in_the_fastest_cycle(study):
    _, res = study
    failed = res.runs[res.runs["status"] != "ok"]
    assert set(failed["status"]) <= {"newton_failed"}
    assert not failed["strategy"].isin(["mpc", "none", "qp", "wls"]).any()
    assert (failed["trajectory.cycle_time"] == res.runs["trajectory.cycle_time"].min()).all()
