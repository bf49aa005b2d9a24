"""`validate` refuses everything `run` would refuse: exit 2, nothing run, the field, value and expectation named."""

from pathlib import Path

import pytest

from studies.cli import main

ROOT = Path(__file__).resolve().parents[1]
SEED = str(ROOT / "studies" / "seed_cases.toml")

BAD = [  # (--set item, what the one-line error must say)
    ("scenario.system=six_link", "unknown system 'six_link'"),
    (
        "scenario.trajectory.kind=spiral",
        "trajectory.kind: expected one of ['arctan', 'pick_and_place', 'quintic', 'sinusoid']",
    ),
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
    ('storage.signals=["all", "s"]', '"all" stores every signal and comes alone'),
    ('name=".."', "name: String should match pattern"),
    ("repeat=0", "repeat"),
    ("resources.timeout=0", "resources.timeout"),
    ("scenario.limits=0.03\n[resources]\nmax_steps = 1", "expected one TOML value, got more (['resources'] as well)"),
    ("scenario.limits=0.03\nrepeat = 2", "expected one TOML value, got more"),
    (  # all zeros: the constraint Jacobian loses rank (once stored as "LinAlgError: singular matrix")
        "scenario.initial_state.q=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        "initial_state.q: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0] is a singular configuration of two_link",
    ),
    (  # 10 mm off the seed's start (once run and failed as newton_failed)
        "scenario.initial_state.q=[0.0, 0.0, -0.32623458, -0.21667097, -0.18752428, -0.588]",
        "initial_state.q: [0.0, 0.0, -0.32623458, -0.21667097, -0.18752428, -0.588] violates the constraints of "
        "two_link by 0.00858 (m), more than 1e-06 m",
    ),
    ("report.weights=[1.0, 2.0, 3.0]", "report.weights: expected 2 weights (one per servo row of two_link), got 3"),
    (
        'override_builtins=["nope"]',
        "override_builtins: 'nope' names no built-in strategy or estimator; the built-ins are ['backward_difference', ",
    ),
    (
        'strategies=[{ name = "lex", params = { levels = [[1, 2, 3]] } }]',
        "strategy_params.levels: expected 2 positive level numbers (one per servo row), got [1, 2, 3]",
    ),
    (
        'strategies=[{ name = "lex", params = { priority = [[1, 0, 2]] } }]',
        "strategy_params.priority: expected the 2 servo rows 0..1, got [1, 0, 2]",
    ),
]


MPC = [  # mpc parameters that make no sense, as the strategies of the limits study
    ("block = 2.0", "block: expected at most the horizon"),
    ("horizon = 1e6", "blocks, more than 1000"),
    ("q_v = -1.0", "q_v: expected a finite number >= 0"),
    ("r = -1.0", "r: expected a finite number >= 0"),
    ('warm_start = "no"', "warm_start: expected true or false"),
    ("priority_ratio = -0.5", "priority_ratio: expected a finite number >= 0"),
]
LIMITS = str(ROOT / "studies" / "limits.toml")


@pytest.mark.parametrize(("params", "says"), MPC, ids=[m[0] for m in MPC])
def test_mpc_parameters_that_make_no_sense_are_refused(params, says, capsys):
    item = f'strategies=[{{name = "mpc", params = {{{params}}}}}]'
    assert main(["validate", LIMITS, "--set", item]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and err.startswith("error: ") and len(err.splitlines()) == 1, err


@pytest.mark.parametrize(("item", "says"), BAD, ids=[b[0] for b in BAD])
def test_validate_and_run_refuse_with_the_field_named(item, says, tmp_path, capsys):
    assert main(["validate", SEED, "--set", item]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and err.startswith("error: ") and len(err.splitlines()) == 1, err
    out = tmp_path / "out"
    assert main(["run", SEED, "--set", item, "--out", str(out), "--quiet"]) == 2
    assert says in capsys.readouterr().err
    assert not out.exists()  # nothing ran, nothing written


def test_a_large_grid_is_refused_before_it_is_expanded(capsys):
    """Seven axes of ten values: 3e7 runs, refused at once (counted, never expanded)."""
    import time

    axes = [f"axes.product.{p}=[{', '.join(str(0.01 * (k + 1)) for k in range(10))}]" for p in (
        "limits", "trajectory.speed", "gains.P", "gains.D", "h", "duration", "system_params.m1"
    )]  # fmt: skip
    clock = time.perf_counter()
    assert main(["validate", SEED, *[a for item in axes for a in ("--set", item)]]) == 2
    assert time.perf_counter() - clock < 5.0
    assert "3e+07 runs" in capsys.readouterr().err
    assert main(["validate", SEED, "--set", "resources.max_runs=2"]) == 2  # the seed study has 3
    assert "more than resources.max_runs = 2" in capsys.readouterr().err


def test_an_explicit_resource_bound_lets_a_long_run_through(capsys):
    assert main(["validate", SEED, "--set", "scenario.duration=3000.0"]) == 2
    assert main(["validate", SEED, "--set", "scenario.duration=3000.0", "--set", "resources.max_steps=2000000"]) == 0


CORPUS = [  # (--set item, a word the one-line error must name): more bad values, each refused before running
    ("scenario.gains.P=-1.0", "gains.P"),
    ("scenario.gains.D=nan", "gains.D"),
    ("scenario.limits=-1.0", "limits"),
    ("scenario.limits=0.0", "limits"),
    ("scenario.limits=nan", "limits"),
    ("scenario.h=0.0", "h"),
    ("scenario.h=-0.002", "h"),
    ("scenario.duration=0.0", "duration"),
    ("scenario.measurement.noise=-1e-6", "noise"),
    ("scenario.measurement.quantization=nan", "quantization"),
    ("scenario.measurement.seed=1.5", "seed"),
    ("scenario.system_params.m1=-0.2", "m1"),
    ("scenario.system_params.L1=nan", "L1"),
    ('scenario.system_params.m1="0.2"', "m1"),
    ("scenario.plant.substeps=0", "substeps"),
    ("scenario.plant.mismatch.m2=inf", "mismatch"),
    ("scenario.trajectory={ speed = 3.0 }", "kind"),
    ("scenario.trajectory.speed=inf", "speed"),
    ("scenario.initial_state={ q = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], offset = [0.0, 0.0] }", "offset"),
    ('scenario.initial_state.q="zeros"', "q"),
    ("scenario.weights=[1.0, -1.0]", "weights"),
    ("scenario.weights=[1.0, nan]", "weights"),
    ("scenario.priority=[0, 1, 2]", "priority"),
    ("scenario.priority=[-1, 0]", "priority"),
    ('cases=[{ label = "A", strategy = "nope" }]', "nope"),
    ("scenario.bogus=1.0", "bogus"),
    ('repeat="3"', "repeat"),
    ("repeat=1001", "repeat"),
    ("storage.every=0", "every"),
    ('storage.signals="s"', "signals"),
    ('strategies=[{ name = "nope" }]', "nope"),
    ('strategies=[{ name = "qp", params = { backend = "gurobi" } }]', "backend"),
    ('strategies=[{ name = "mpc", params = { horizon = -1.0 } }]', "horizon"),
    ('strategies=[{ name = "wls", params = { form = ["x"] } }]', "form"),
    ('cases=[{ label = "A" }, { label = "A" }]', "labels"),
    ('axes.zip={ "gains.P" = [9.0, 25.0], "gains.D" = [6.0] }', "zip"),
    ("axes.product.limits=[]", "limits"),
    ('axes.product.h=["0.002"]', "h"),
    ('plugins=["missing.py"]', "missing.py"),
    ("report.score=best", "score"),
    ("report.weights=[nan]", "weights"),
    ("bound.max_iter=-1", "max_iter"),
    ('bound.enabled="yes"', "enabled"),
    ("resources.max_steps=0", "max_steps"),
    ("resources.timeout=nan", "timeout"),
    ('name="a/b"', "name"),
    ('name=""', "name"),
    ("description=3", "description"),
]


@pytest.mark.parametrize(("item", "names"), CORPUS, ids=[c[0] for c in CORPUS])
def test_a_corpus_of_bad_values_is_refused_in_one_line(item, names, capsys):
    assert main(["validate", SEED, "--set", item]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert names in err, err
