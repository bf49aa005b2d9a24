"""Encoders and the built-in estimators in both closed loops (dynamics/compiled/sensing.py).

The seed arm and a closed chain (five_bar) in a saturated scenario, each
built-in estimator with coordinates and noise, 16- and 20-bit encoders and
encoders with noise: the compiled loop's trajectories are the Python loop's
to 1e-9, statuses and messages alike; a reading no configuration has ends
both runs at the same step with the same words; ``auto`` compiles a
:class:`~dynamics.sensors.Sensors` with a built-in estimator and nothing
else of the kind.
"""

import pytest
from test_engines import assert_same_run, study_setup

from dynamics.errors import ParameterError
from dynamics.estimators import Kalman
from dynamics.sensors import Sensors, resolution_from_bits
from reduction import simulate
from reduction.registry import get_strategy

#: (study, torque limit (N m)): the seed arm and a closed chain, limits reached
SYSTEMS = [("seed_cases", 0.03), ("five_bar", 0.015)]
ESTIMATORS = [
    ("backward_difference", {}),
    ("lowpass", {}),
    ("kalman", {}),
    ("kalman", {"positions": "filtered", "velocity": "instant"}),
]
SENSORS = {
    "coordinates+noise": dict(noise=1e-6, seed=3),
    "16 bits": dict(encoder_resolution=resolution_from_bits(16)),
    "20 bits": dict(encoder_resolution=resolution_from_bits(20)),
    "20 bits+noise": dict(encoder_resolution=resolution_from_bits(20), encoder_noise=2e-5, seed=2),
}


def both(setup, sensors, strategy="seed"):
    setup = setup.replace(measurement=sensors)
    return [simulate(setup, get_strategy(strategy)(), engine=engine) for engine in ("python", "compiled")]


def _grid():
    """Each estimator on the seed arm; on the five-bar ``kalman`` by default (slow: the others)."""
    for study, limits in SYSTEMS:
        for estimator, params in ESTIMATORS:
            covered = study == "seed_cases" or (estimator == "kalman" and not params)
            marks = () if covered else (pytest.mark.slow,)
            yield pytest.param(study, limits, estimator, params, marks=marks, id=f"{estimator}{params or ''}-{study}")


@pytest.mark.parametrize("study, limits, estimator, params", list(_grid()))
def test_every_builtin_estimator_runs_the_same_in_both_engines(study, limits, estimator, params):
    setup = study_setup(study, limits, duration=2.0)
    for label, kw in SENSORS.items():
        sensors = Sensors(setup.model, estimator=estimator, estimator_params=params, **kw)
        py, cc = both(setup, sensors)
        assert py.status == "ok", (label, py.message)
        assert_same_run(py, cc)
        assert py.held.sum() >= 10, label  # a run the reduction shaped


def test_a_reading_no_configuration_has_ends_both_runs_alike():
    """Five-bar encoders with 1 rad of noise: a reading of half a turn away, at the second step, in both loops."""
    setup = study_setup("five_bar", 0.015, duration=0.5)
    sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(16), encoder_noise=1.0, seed=1)
    py, cc = both(setup, sensors)
    assert py.status == "measurement_failed" and py.t.size == 2
    assert py.message.startswith("at t=0.002 s: measurement: the measured angles [")
    assert_same_run(py, cc)


def test_a_later_failure_is_at_the_same_step():
    """0.45 rad of noise and a Kalman filter that trusts its model: the reconstruction fails at step 34 in both."""
    setup = study_setup("five_bar", 0.015, duration=0.5)
    slow = {"position_noise": 1.0, "accel_noise": 0.01}
    sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(16), encoder_noise=0.45, seed=0,
                      estimator="kalman", estimator_params=slow)  # fmt: skip
    py, cc = both(setup, sensors)
    assert py.status == "measurement_failed" and py.t.size == 35
    assert py.message.startswith("at t=0.068 s: measurement: the measured angles [")
    assert_same_run(py, cc)


def test_auto_compiles_builtin_estimators_only():
    setup = study_setup("seed_cases", 0.03, duration=0.1)
    for name in ("backward_difference", "lowpass", "kalman"):
        sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(17), estimator=name)
        assert simulate(setup.replace(measurement=sensors)).engine == "compiled"

    class MyKalman(Kalman):
        name = "my_kalman"

    plugin = setup.replace(measurement=Sensors(setup.model, encoder_resolution=1e-5, estimator=MyKalman()))
    assert simulate(plugin).engine == "python"
    with pytest.raises(ParameterError, match=r"engine: .*measurement Sensors with estimator 'my_kalman' .*MyKalman"):
        simulate(plugin, engine="compiled")

    class OwnSensors(Sensors):
        pass

    own = setup.replace(measurement=OwnSensors(setup.model, encoder_resolution=1e-5))
    assert simulate(own).engine == "python"
    with pytest.raises(ParameterError, match="engine: .*measurement OwnSensors"):
        simulate(own, engine="compiled")
