"""What the committed ``results/mpc_tuning`` must show (docs/findings.md, "mpc's own parameters").

Like ``test_committed_claims.py`` these tests read ``results/`` on purpose: the defaults of ``mpc``
(horizon 1.6 s, block 0.04 s, r 1e-4) are justified by this table, so the claims are asserted.
"""

from pathlib import Path

import pytest

from studies import report as rp

RESULTS = Path(__file__).resolve().parents[2] / "results"
KEY = ["strategy_params.horizon", "strategy_params.block", "strategy_params.r"]
DEFAULT = (1.6, 0.04, 1e-4)


@pytest.fixture(scope="module")
def gaps():
    """Mean gap to the bound (ISE ratio) of each mpc setting over the 12 grid points, and qp's."""
    res = rp.load_results(RESULTS / "mpc_tuning")
    assert len(res.ok) == len(res.runs) == 336  # every run ok
    ok = res.ok
    assert ok["gap"].notna().all() and ok["gap"].min() >= 1 - 1e-9  # the bound is never worse
    mpc = ok[ok["strategy"] == "mpc"].groupby(KEY)["gap"].agg(["mean", "size"])
    assert len(mpc) == 27 and (mpc["size"] == 12).all()
    return mpc["mean"], ok.loc[ok["strategy"] == "qp", "gap"].mean()


def test_every_mpc_setting_halves_qps_gap(gaps):
    mpc, qp = gaps
    assert mpc.max() < 0.5 * qp  # measured: 2.25 at worst against qp's 4.73


def test_the_defaults_are_within_three_percent_of_the_best_setting(gaps):
    mpc, _ = gaps
    assert mpc[DEFAULT] <= 1.03 * mpc.min()  # measured: 1.70 against 1.67 (block 0.08 s)


def test_a_short_horizon_costs_and_the_torque_weight_does_not_matter(gaps):
    mpc, _ = gaps
    short = mpc.xs(0.8, level="strategy_params.horizon")
    assert short.min() >= 1.1 * mpc[DEFAULT]  # measured: 0.8 s at best 1.89, against 1.70
    by_r = mpc.groupby(level=["strategy_params.horizon", "strategy_params.block"])
    assert (by_r.max() / by_r.min()).max() < 1.01  # r from 1e-5 to 1e-3: under 1 % at every (horizon, block)
