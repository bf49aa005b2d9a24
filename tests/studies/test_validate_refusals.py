"""What ``validate`` refuses before anything runs: a path outside the workspace, strategy numbers out of range."""

import math

import pytest

from dynamics.errors import ParameterError
from reduction.registry import get_strategy, registered
from studies.cli import main

Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"
SPEC = f"""
name = "refusals"
[scenario]
duration = 3.0
limits = 0.05
initial_state = {{ q = {Q0} }}
"""


def _spec(tmp_path, extra=""):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC + extra)
    return str(path)


@pytest.mark.parametrize(
    "trajectory, where",
    [
        ('{ kind = "arctan", width = 1.2 }', "t=0 s"),  # starts beyond the reach
        ('{ kind = "quintic", start = [0.0, -0.6], end = [0.0, 0.6], t_start = 0.0, t_end = 2.0 }', "t=1 s"),
    ],
)
def test_validate_refuses_a_path_outside_the_workspace_naming_the_field(tmp_path, capsys, trajectory, where):
    spec = _spec(tmp_path, f"trajectory = {trajectory}\n")
    assert main(["validate", spec]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "run 0 (none): trajectory: reference path leaves the workspace" in err
    assert where in err and "point (" in err
    # run refuses it alike, before any run is stored
    out = tmp_path / "out"
    assert main(["run", spec, "--out", str(out), "--quiet"]) == 2
    assert not (out / "runs.parquet").exists()


def test_validate_refuses_a_path_that_leaves_the_workspace_only_late_in_the_run(tmp_path, capsys):
    late = '{ kind = "quintic", start = [-0.2, -0.6], end = [0.7, -0.6], t_start = 1.0, t_end = 2.0 }'
    assert main(["validate", _spec(tmp_path, f"trajectory = {late}\n")]) == 2
    assert "trajectory: reference path leaves the workspace" in capsys.readouterr().err
    # the same path over a run that ends before it leaves: accepted
    assert main(["validate", _spec(tmp_path, f"trajectory = {late}\n"), "--set", "scenario.duration=1.5"]) == 0


@pytest.mark.parametrize("strategy", ["qp", "lex"])
@pytest.mark.parametrize("value", ["-1e-6", "inf", "nan", "-inf"])
def test_validate_refuses_a_regularization_out_of_range(tmp_path, capsys, strategy, value):
    extra = f'[[strategies]]\nname = "{strategy}"\nparams = {{ regularization = {value} }}\n'
    assert main(["validate", _spec(tmp_path, extra)]) == 2
    err = capsys.readouterr().err
    assert "strategy_params.regularization: expected a finite number >= 0" in err and f"got {float(value)!r}" in err


@pytest.mark.parametrize("strategy", ["qp", "lex"])
def test_a_zero_or_positive_regularization_is_accepted(tmp_path, strategy):
    extra = f'[[strategies]]\nname = "{strategy}"\nparams = {{ regularization = [0.0, 1e-3] }}\n'
    assert main(["validate", _spec(tmp_path, extra)]) == 0


def test_every_built_in_number_parameter_is_checked_for_range_or_by_its_constructor():
    """A negative, infinite or NaN value of any built-in's number parameter is refused by its constructor.

    (``sns``'s ``max_condition`` may be infinite: no condition limit.)
    """
    may_be_infinite = {("sns", "max_condition")}
    checked = set()
    for name, (cls, origin) in registered().items():
        if origin != "built-in":
            continue
        for key, default in cls.parameters.items():
            if isinstance(default, bool) or not isinstance(default, int | float):
                continue
            bad = [-1.0, math.nan] + ([] if (name, key) in may_be_infinite else [math.inf])
            for value in bad:
                with pytest.raises(ParameterError, match=key):
                    get_strategy(name)(**{key: value})
            checked.add((name, key))
    assert {("qp", "regularization"), ("lex", "regularization"), ("mpc", "horizon"), ("sns", "max_condition")} <= (
        checked
    )
