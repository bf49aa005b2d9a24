"""``[scenario.measurement]`` with encoders and estimators: built as Sensors, refused by field name."""

import pytest

from dynamics import Measurement
from dynamics.errors import SpecError
from dynamics.sensors import Sensors
from studies.runner import build, run_id, scenario_params
from studies.spec import resolve_scenario

Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]


def scenario(**measurement):
    return resolve_scenario({"initial_state": {"q": Q0}, "measurement": measurement})


def test_encoder_bits_and_an_estimator_build_sensors():
    setup, _ = build(scenario(encoder_bits=17, estimator="kalman", estimator_params={"accel_noise": 2.0}, seed=4))
    m = setup.measurement
    assert isinstance(m, Sensors) and m.seed == 4
    assert m.resolution.tolist() == pytest.approx([2 * 3.141592653589793 / 2**17] * 2)
    assert m.estimator.name == "kalman" and m.estimator.params["accel_noise"] == 2.0
    setup, _ = build(scenario(encoder_resolution=[1e-4, 2e-4]))
    assert setup.measurement.resolution.tolist() == [1e-4, 2e-4]


def test_without_sensor_fields_the_run_and_its_id_are_as_before():
    sc = scenario()
    setup, _ = build(sc)
    assert type(setup.measurement) is Measurement
    assert set(scenario_params(sc)["measurement"]) == {"kind", "noise", "quantization", "seed"}
    assert run_id(sc) != run_id(scenario(encoder_bits=20))


@pytest.mark.parametrize(
    "measurement, match",
    [
        ({"encoder_bits": 17, "encoder_resolution": 1e-4}, "not both"),
        ({"kind": "exact", "encoder_bits": 17}, "kind = 'exact'"),
        ({"estimator_params": {"cutoff": 5.0}}, "without an 'estimator'"),
        ({"encoder_bits": 17, "noise": 1e-6}, "use 'encoder_noise'"),
        ({"encoder_noise": 1e-4}, "without encoders"),
    ],
)
def test_contradictions_are_refused_by_the_spec(measurement, match):
    with pytest.raises(SpecError, match=match):
        scenario(**measurement)


@pytest.mark.parametrize(
    "measurement, path",
    [
        ({"encoder_bits": 0}, r"^measurement\.encoder_bits: expected integers from 1 to 40"),
        ({"encoder_bits": [16, 18, 20]}, r"^measurement\.encoder_resolution: "),
        ({"estimator": "observer"}, r"^measurement\.estimator: expected one of"),
        ({"estimator": "lowpass", "estimator_params": {"cutoff": -3.0}}, r"^measurement\.estimator_params\.cutoff: "),
        ({"estimator": "lowpass", "estimator_params": {"cutoff": 300.0}}, r"Nyquist"),
        ({"estimator": "kalman", "estimator_params": {"gain": 1.0}}, r"^measurement\.estimator_params: .*unknown"),
    ],
)
def test_bad_sensor_values_name_their_spec_field(measurement, path):
    with pytest.raises(SpecError, match=path):
        build(scenario(**measurement))


def test_encoder_jitter_is_repeated_over_the_noise_seeds_and_bare_encoders_are_not():
    from studies.spec import repetitions

    jitter, bare = scenario(encoder_bits=20, encoder_noise=6e-6), scenario(encoder_bits=20)
    out = repetitions([jitter, bare], 3)
    assert [sc.measurement.seed for sc in out] == [0, 1, 2, 0]
    assert len({run_id(sc) for sc in out}) == 4
