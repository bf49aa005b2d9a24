"""Every strategy's parameters checked when it is made: kinds from the defaults, ranges by the strategy."""

import pytest

from dynamics.errors import ParameterError
from reduction.registry import get_strategy, make_strategy, registered


@pytest.mark.parametrize("name", sorted(registered()))
def test_every_built_in_takes_its_own_defaults(name):
    cls = get_strategy(name)
    assert make_strategy(name, **cls.parameters).params == cls.parameters


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("mpc", {"warm_start": "no"}, r"^warm_start: expected true or false"),
        ("mpc", {"horizon": "1.6"}, r"^horizon: expected a number"),
        ("mpc", {"horizon": 1e6}, r"^horizon: horizon / block = 2.5e\+07 blocks, more than 1000"),
        ("mpc", {"block": 2.0}, r"^block: expected at most the horizon"),
        ("mpc", {"q_v": -1.0}, r"^q_v: expected a finite number >= 0"),
        ("mpc", {"r": -1e-4}, r"^r: "),
        ("mpc", {"priority_ratio": -0.5}, r"^priority_ratio: "),
        ("mpc", {"q_T": float("nan")}, r"^q_T: expected a number"),
        ("sns", {"max_condition": 0.5}, r"^max_condition: expected a number >= 1"),
        ("row-drop", {"priority": 1}, r"^priority: expected a list"),
        ("wls", {"form": 3}, r"^form: expected one of"),
    ],
)
def test_nonsense_parameters_are_refused_by_name(name, params, match):
    with pytest.raises(ParameterError, match=match):
        make_strategy(name, **params)


def test_numbers_accept_integers_but_integers_refuse_fractions():
    assert make_strategy("mpc", horizon=2).params["horizon"] == 2

    from reduction import ReductionStrategy

    class Counted(ReductionStrategy):
        name = "counted"
        parameters = {"rounds": 3, "anything": None}

    assert Counted(rounds=4, anything={"x": 1}).params["rounds"] == 4
    with pytest.raises(ParameterError, match=r"^rounds: expected an integer"):
        Counted(rounds=2.5)
