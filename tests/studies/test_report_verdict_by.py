"""``[report] verdict_by``: the verdict also per value of a run parameter (a sensor level), from its runs."""

import json

import pandas as pd
import pytest

from dynamics.errors import SpecError
from studies import report as rp
from studies.checks import check_runs
from studies.spec import load_spec

#: Worst-case tail (m) per case and strategy: mpc best ideal and at 20 bits, qp best at 16 bits.
TAIL = {
    "ideal": {"qp": 0.030, "mpc": 0.012},
    "20 bit": {"qp": 0.031, "mpc": 0.013},
    "16 bit": {"qp": 0.033, "mpc": 0.05},
}


def _study(folder, by="label"):
    rows = [
        {"run_id": f"{case}{s}", "label": case, "strategy": s, "status": "ok", "norm_max_late": v,
         "norm_rms_late": v / 3, "s1_rms": v / 4, "s2_rms": v / 5, "u_tv": 0.1}
        for case, by_strategy in TAIL.items() for s, v in by_strategy.items()
    ]  # fmt: skip
    cases = [{"label": "ideal"}, {"label": "20 bit"}, {"label": "16 bit"}]  # the spec's order, not the runs'
    pd.DataFrame(rows[::-1]).to_parquet(folder / "runs.parquet")
    (folder / "manifest.json").write_text(json.dumps({"spec": {"cases": cases, "report": {"verdict_by": by}}}))
    return rp.load_results(folder)


def test_each_value_gets_its_own_best_and_margin(tmp_path):
    lines = rp.verdict(_study(tmp_path))
    worst = [x for x in lines if x.startswith("- at label = ") and "worst case" in x]
    assert [x.split(":")[0] for x in worst] == ["- at label = ideal", "- at label = 20 bit", "- at label = 16 bit"]
    assert "`mpc` (worst 12 mm), 2.5x better than `qp` (30 mm)" in worst[0]
    assert "`mpc` (worst 13 mm), 2.38x better than `qp` (31 mm)" in worst[1]
    assert "`qp` (worst 33 mm), 1.52x better than `mpc` (50 mm)" in worst[2]
    assert sum("at label = " in x and "tracking" in x for x in lines) == 3


def test_without_verdict_by_there_is_no_line_per_value(tmp_path):
    assert not any(x.startswith("- at ") for x in rp.verdict(_study(tmp_path, by=None)))


def test_a_verdict_by_that_names_no_run_parameter_is_refused_at_validate(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "s"\n[scenario]\nduration = 0.1\ninitial_state = { q = [0.0, 0.0, -0.33623458, -0.21667097, '
        '-0.18752428, -0.588] }\n[[cases]]\nlabel = "a"\n[report]\nverdict_by = "encoder_bits"\n'
    )
    with pytest.raises(SpecError, match=r"report.verdict_by: 'encoder_bits' is no run parameter; expected one of"):
        check_runs(*load_spec(spec))
