"""``[scenario.actuator]``: built as an Actuator, refused by field name, absent from the ids of runs without it."""

import pytest

from dynamics.actuator import Actuator
from dynamics.errors import SpecError
from studies.runner import build, run_engine, run_id, scenario_params
from studies.spec import resolve_scenario

Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]


def scenario(actuator=None, **over):
    spec = {"initial_state": {"q": Q0}, **over}
    if actuator is not None:
        spec["actuator"] = actuator
    return resolve_scenario(spec)


def test_an_actuator_table_builds_the_actuator_and_runs_compiled():
    sc = scenario({"delay_steps": 2, "rate_limit": [3.0, 4.0], "time_constant": 0.01, "known": False})
    setup, _ = build(sc)
    assert setup.actuator == Actuator(2, (3.0, 4.0), 0.01, False)
    assert setup.known_rates is None  # blind
    assert run_engine(sc) == run_engine(scenario()) == "compiled"  # the compiled loop has the actuator too
    assert run_engine(sc, "python") == "python"
    assert build(scenario({"rate_limit": 3.0}))[0].known_rates.tolist() == [3.0, 3.0]


def test_without_an_actuator_the_run_id_is_as_before():
    sc = scenario()
    assert "actuator" not in scenario_params(sc)
    assert build(sc)[0].actuator is None
    assert run_id(sc) != run_id(scenario({"rate_limit": 3.0}))


@pytest.mark.parametrize(
    "actuator, match",
    [
        ({"delay_steps": -1}, r"actuator\.delay_steps"),
        ({"delay_steps": 1.5}, r"actuator\.delay_steps"),
        ({"rate_limit": 0.0}, r"actuator\.rate_limit: .*rates > 0"),
        ({"rate_limit": -2.0}, r"actuator\.rate_limit"),
        ({"time_constant": -0.1}, r"actuator\.time_constant"),
        ({"time_constant": "inf"}, r"actuator\.time_constant"),
        ({"tau": 0.1}, r"actuator\.tau"),
    ],
)
def test_bad_actuator_values_are_refused_by_the_spec(actuator, match):
    with pytest.raises(SpecError, match=match):
        scenario(actuator)


def test_a_per_input_list_of_the_wrong_length_names_its_field():
    with pytest.raises(SpecError, match=r"^actuator.*rate_limit: expected one number or 2"):
        build(scenario({"rate_limit": [1.0, 2.0, 3.0]}))
