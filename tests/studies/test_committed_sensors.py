"""What the committed sensors studies must show (issue 19; docs/sensors.md, "The sensors studies").

These tests read ``results/`` on purpose, like ``test_committed_claims.py``: the claims the README
and docs/sensors.md make of ``results/sensors`` and ``results/sensors_five_bar``.
"""

from pathlib import Path

import pytest

from studies import report as rp
from studies.report.variants import without_label

RESULTS = Path(__file__).resolve().parents[2] / "results"
S1_SLACK = 0.5e-3  # m: "mpc[mode=priority]'s s1 within 0.5 mm of seed's"


def _tables(study, runs):
    res = rp.load_results(RESULTS / study)
    assert len(res.ok) == len(res.runs) == runs  # every run ok
    ok = res.ok.assign(variant=[without_label(v, lab) for v, lab in zip(res.ok["variant"], res.ok["label"])])
    return ok.pivot_table(index="label", columns="variant", values=["norm_max_late", "s1_max_late"], aggfunc="mean")


@pytest.fixture(scope="module")
def arm():
    return _tables("sensors", 198)


@pytest.fixture(scope="module")
def five_bar():
    return _tables("sensors_five_bar", 49)


def _ratio(t, case):
    tail = t["norm_max_late"].loc[case]
    per_step = tail[[v for v in tail.index if not v.startswith("mpc")]]
    return tail["mpc"] / per_step.min()


@pytest.mark.parametrize("case", ["20 bit, backward difference", "20 bit, kalman", "20 bit + jitter, kalman"])
def test_at_twenty_bits_mpc_keeps_its_lead_and_priority_keeps_s1(arm, case):
    assert _ratio(arm, case) <= 0.7  # the target (measured 0.39-0.40)
    s1 = arm["s1_max_late"].loc[case]
    assert s1["mpc[mode=priority]"] <= s1["seed"] + S1_SLACK


def test_encoders_cost_mpc_least_with_kalman_and_most_with_a_lowpass(arm):
    for bits in (16, 18, 20, 22):
        kalman, lowpass = _ratio(arm, f"{bits} bit, kalman"), _ratio(arm, f"{bits} bit, lowpass 100 Hz")
        assert kalman <= _ratio(arm, f"{bits} bit, backward difference") + 0.01 and kalman < lowpass
    assert _ratio(arm, "16 bit, backward difference") > _ratio(arm, "ideal") + 0.1  # 16 bits cost it
    assert (
        arm["s1_max_late"].loc["16 bit, lowpass 100 Hz", "mpc[mode=priority]"]
        > 10 * arm["s1_max_late"].loc["ideal", "mpc[mode=priority]"]
    )


def test_mpc_must_know_the_rate_and_seed_gains_from_knowing_it(arm):
    tail = arm["norm_max_late"]
    known, blind = tail.loc["rate 0.25 N m/s, known"], tail.loc["rate 0.25 N m/s, blind"]
    assert _ratio(arm, "rate 0.25 N m/s, known") < 0.5 < 1.0 < _ratio(arm, "rate 0.25 N m/s, blind")
    assert known["mpc"] < blind["mpc"] / 3 and known["seed"] < blind["seed"] / 1.5
    for v in ("qp", "wls", "sns"):  # per-step box optimisers tie known and blind
        assert known[v] == pytest.approx(blind[v], rel=0.02)


def test_friction_compensation_restores_the_priority_row(arm):
    s1 = arm["s1_max_late"]
    assert (
        s1.loc["friction, compensated", "mpc[mode=priority]"] < s1.loc["friction, plant only", "mpc[mode=priority]"] / 5
    )


def test_on_the_five_bar_sixteen_bits_with_the_backward_difference_reverse_the_ranking(five_bar):
    assert _ratio(five_bar, "ideal") < 0.5
    assert _ratio(five_bar, "16 bit, backward difference") > 1.0
    assert _ratio(five_bar, "16 bit, kalman") < _ratio(five_bar, "16 bit, backward difference")
    assert _ratio(five_bar, "18 bit, kalman") < 0.5
