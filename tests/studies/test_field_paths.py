"""The layers below ``studies`` name quantities; ``studies`` names the spec field path."""

import pytest

from dynamics.errors import ParameterError, SpecError
from studies.runner import build
from studies.spec import resolve_scenario, spec_field

Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]


def scenario(**fields):
    return resolve_scenario({"initial_state": {"q": Q0}, **fields})


@pytest.mark.parametrize(
    "fields, path",
    [
        ({"system_params": {"m1": -1.0}}, r"^system_params\.m1: "),
        ({"system_params": {"mass": 1.0}}, r"^system_params\.mass: .*no parameter"),
        ({"trajectory": {"kind": "arctan", "speed": -2.0}}, r"^trajectory\.speed: "),
        ({"trajectory": {"kind": "spiral"}}, r"^trajectory\.kind: "),
        ({"plant": {"mismatch": {"L1": 0.0}}}, r"^plant\.mismatch\.L1: "),
        ({"strategy": "qp", "strategy_params": {"backend": "gurobi"}}, r"^strategy_params\.backend: "),
        ({"strategy": "seed", "strategy_params": {"gain": 1.0}}, r"^strategy_params\.gain: "),
    ],
)
def test_bad_values_name_their_spec_field(fields, path):
    with pytest.raises(SpecError, match=path):
        build(scenario(**fields))


def test_spec_field_maps_only_parameter_errors():
    with pytest.raises(SpecError, match=r"^measurement\.kind: expected"):
        with spec_field("measurement"):
            raise ParameterError("kind", "expected one of ['exact']")
    with pytest.raises(KeyError):
        with spec_field("measurement"):
            raise KeyError("other")
