"""`validate` refuses everything `run` would refuse: exit 2, nothing run, the field, value and expectation named."""

from pathlib import Path

import pytest

from studies.cli import main

ROOT = Path(__file__).resolve().parents[1]
SEED = str(ROOT / "studies" / "seed_cases.toml")

BAD = [  # (--set item, what the one-line error must say)
    ("scenario.system=six_link", "unknown system 'six_link'"),
    ("scenario.trajectory.kind=spiral", "trajectory.kind: expected one of ['arctan', 'quintic', 'sinusoid']"),
    ("scenario.trajectory.sped=3.0", "unexpected keyword argument 'sped'"),
    ("scenario.system_params.m9=1.0", "system_params.m9: two_link has no parameter(s) ['m9']"),
    ("scenario.plant.mismatch.m9=1.0", "plant.mismatch.m9"),
    ("scenario.initial_state.q=[0.0, 0.0]", "initial_state.q: expected 6 numbers for two_link, got 2"),
    ("scenario.initial_state.y=[0.0]", "initial_state.y: expected 6 numbers"),
    ("scenario.limits=[0.04, 0.04, 0.04]", "limits: expected one number or 2 (one per input of two_link), got 3"),
    ("scenario.weights=[1.0]", "weights: expected 2 positive numbers (one per servo row)"),
    ("scenario.priority=[0, 0]", "priority: expected distinct servo rows 0..1"),
    ("scenario.priority=[0, 5]", "priority: expected distinct servo rows 0..1"),
    ('scenario.h="0.002"', "scenario.h: Input should be a valid number (got '0.002')"),
    ('scenario.trajectory.width="0.4"', "width: expected a number, got the string '0.4'"),
    ("scenario.duration=inf", "duration: expected a finite number, got inf"),
    ("scenario.h=inf", "h: expected a finite number, got inf"),
    ("scenario.duration=1e9", "more than resources.max_steps = 1000000"),
    ("scenario.h=1e-12", "more than resources.max_steps"),
    ("scenario.gains.P=inf", "gains.P: expected a finite number, got inf"),
    ("scenario.measurement.noise=inf", "measurement.noise: expected a finite number, got inf"),
    ("scenario.initial_state.q=[nan, 0.0, 0.0, 0.0, 0.0, 0.0]", "initial_state.q[0]: expected a finite number"),
    ("scenario.measurement.kind=magic", "scenario.measurement.kind: Input should be 'backward_difference' or 'exact'"),
    ("scenario.strategy_params.bogus=1", "strategy_params.bogus: strategy 'none' has no parameter(s) ['bogus']"),
    ("axes.product.limitz=[0.1]", "axes.product.limitz: no such scenario field"),
    ('report.show=["Z"]', "report.show: 'Z' names no run"),
    ('report.reference=["Q"]', "report.reference: 'Q' names no case or variant"),
    ('report.baseline="foo"', "report.baseline: 'foo' names no variant"),
    ('storage.signals=["x"]', "storage.signals: unknown signal 'x'"),
    ('name=".."', "name: String should match pattern"),
    ("repeat=0", "repeat"),
    ("resources.timeout=0", "resources.timeout"),
]


@pytest.mark.parametrize(("item", "says"), BAD, ids=[b[0] for b in BAD])
def test_validate_and_run_refuse_with_the_field_named(item, says, tmp_path, capsys):
    assert main(["validate", SEED, "--set", item]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and err.startswith("error: ") and len(err.splitlines()) == 1, err
    out = tmp_path / "out"
    assert main(["run", SEED, "--set", item, "--out", str(out), "--quiet"]) == 2
    assert says in capsys.readouterr().err
    assert not out.exists()  # nothing ran, nothing written


def test_an_explicit_resource_bound_lets_a_long_run_through(capsys):
    assert main(["validate", SEED, "--set", "scenario.duration=3000.0"]) == 2
    assert main(["validate", SEED, "--set", "scenario.duration=3000.0", "--set", "resources.max_steps=2000000"]) == 0
