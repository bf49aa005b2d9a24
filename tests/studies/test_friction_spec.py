"""``[scenario.plant.friction]``: built into the run's setup, refused by field name, absent from old run ids."""

import numpy as np
import pytest

from dynamics.errors import SpecError
from studies.runner import build, run_id, scenario_params
from studies.spec import resolve_scenario

Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]


def scenario(friction=None, **plant):
    if friction is not None:
        plant["friction"] = friction
    return resolve_scenario({"initial_state": {"q": Q0}, "plant": plant})


def test_friction_builds_into_the_setup():
    setup, _ = build(scenario({"viscous": 0.05, "coulomb": [0.2, 0.1], "smoothing": 0.1, "compensated": True}))
    f = setup.friction
    assert f.viscous.tolist() == 0.05 and f.coulomb.tolist() == [0.2, 0.1]
    assert (f.smoothing, f.compensated) == (0.1, True)
    assert setup.controller_friction is f
    plant_only, _ = build(scenario({"viscous": 0.05}))
    assert plant_only.friction.coulomb.tolist() == 0.0 and plant_only.friction.smoothing == 0.05
    assert plant_only.controller_friction is None


def test_without_friction_the_run_and_its_parameters_are_as_before():
    sc = scenario()
    setup, _ = build(sc)
    assert setup.friction is None
    assert set(scenario_params(sc)["plant"]) == {"substeps", "mismatch"}  # what the run id hashed before
    with_friction = scenario({"viscous": 0.05})
    assert scenario_params(with_friction)["plant"]["friction"]["viscous"] == 0.05
    assert run_id(sc) != run_id(with_friction) != run_id(scenario({"viscous": 0.05, "compensated": True}))


@pytest.mark.parametrize(
    "friction, path",
    [
        ({"viscous": -0.1}, r"plant\.friction\.viscous"),
        ({"coulomb": [0.1, np.nan]}, r"plant\.friction\.coulomb"),
        ({"coulomb": np.inf}, r"plant\.friction\.coulomb"),
        ({"smoothing": 0.0}, r"plant\.friction\.smoothing: Input should be greater than 0"),
        ({"compensated": "yes"}, r"plant\.friction\.compensated"),
        ({"damping": 0.1}, r"plant\.friction\.damping: Extra inputs"),
    ],
)
def test_bad_friction_values_are_refused_by_the_spec(friction, path):
    with pytest.raises(SpecError, match=path):
        scenario(friction)


@pytest.mark.parametrize(
    "friction, path",
    [
        ({"viscous": [0.1, 0.1, 0.1]}, r"^plant\.friction\.viscous: expected one number or 2 \(one per input\)"),
        ({"coulomb": 0.2, "smoothing": 0.01}, r"^plant\.friction\.smoothing: .*unstable.*expected 3 times"),
    ],
)
def test_friction_the_system_cannot_take_names_its_field(friction, path):
    with pytest.raises(SpecError, match=path):
        build(scenario(friction))


def test_stiff_friction_builds_with_the_substeps_the_error_asks_for():
    setup, _ = build(scenario({"coulomb": 0.2, "smoothing": 0.01}, substeps=3))
    assert setup.plant_substeps == 3 and setup.friction.smoothing == 0.01
