"""Encoders and estimators in the closed loop (Python engine)."""

import numpy as np
import pytest
from bundled import run_setup

from dynamics import Measurement
from dynamics.errors import MeasurementError, ParameterError
from dynamics.sensors import Sensors, resolution_from_bits
from reduction import simulate
from reduction.registry import make_strategy


@pytest.fixture(scope="module")
def case_a():
    return run_setup("seed_cases", "A", duration=6.0)


def tail(res):
    return np.linalg.norm(res.servo_error[res.t >= 2.0], axis=1).max()


def test_exact_encoders_and_the_backward_difference_give_the_coordinate_run(case_a):
    """Angles read exactly, coordinates reconstructed to round-off: the seed's own run to 1e-9."""
    ref = simulate(case_a, engine="python")
    enc = simulate(case_a.replace(measurement=Sensors(case_a.model, encoder_resolution=0.0)), engine="python")
    assert enc.status == ref.status == "ok" and enc.engine == "python"
    np.testing.assert_allclose(enc.q, ref.q, rtol=0, atol=1e-9)
    # torques to 1e-7 N m: a reconstruction's 1e-12 m, differenced over h, moves Newton's last iterate
    np.testing.assert_allclose(enc.u_cmd, ref.u_cmd, rtol=0, atol=1e-7, equal_nan=True)


def test_coordinates_through_sensors_are_the_measurement_bit_for_bit(case_a):
    noisy = dict(noise=1e-6, quantization=1e-7, seed=3)
    ref = simulate(case_a.replace(measurement=Measurement("backward_difference", **noisy)), engine="python")
    res = simulate(case_a.replace(measurement=Sensors(case_a.model, **noisy)), engine="python")
    np.testing.assert_array_equal(res.q, ref.q)


@pytest.mark.parametrize("estimator", ["backward_difference", "kalman"])
def test_seventeen_bit_encoders_keep_case_a_within_a_millimetre(estimator):
    """The issue's target: 17-bit encoders, tail max ||s|| <= 1 mm (noise-free coordinates: 0.186 mm)."""
    setup = run_setup("seed_cases", "A")
    sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(17), estimator=estimator)
    res = simulate(setup.replace(measurement=sensors))
    assert res.status == "ok"
    assert tail(res) <= 1e-3
    assert tail(res) > 0.18e-3  # and no better than exact sensing


def test_the_same_setup_gives_the_same_noisy_run_twice(case_a):
    sensors = Sensors(case_a.model, encoder_resolution=resolution_from_bits(16), encoder_noise=1e-5, seed=7)
    setup = case_a.replace(measurement=sensors, duration=1.0)
    a, b = simulate(setup), simulate(setup)
    np.testing.assert_array_equal(a.q, b.q)


def test_sensors_with_a_builtin_estimator_run_compiled_and_a_subclass_python(case_a):
    """The compiled loop has kernels for Sensors with a built-in estimator (tests/reduction/test_engines_sensing.py)."""
    setup = case_a.replace(measurement=Sensors(case_a.model, encoder_resolution=1e-5), duration=0.1)
    assert simulate(setup).engine == "compiled"
    glitching = case_a.replace(measurement=GlitchingEncoders(case_a.model, encoder_resolution=1e-5), duration=0.1)
    assert simulate(glitching).engine == "python"
    with pytest.raises(ParameterError, match="measurement GlitchingEncoders"):
        simulate(glitching, engine="compiled")


def test_a_lowpass_above_nyquist_is_refused_before_the_run(case_a):
    sensors = Sensors(case_a.model, estimator="lowpass", estimator_params={"cutoff": 400.0})
    with pytest.raises(ParameterError, match="Nyquist"):
        case_a.replace(measurement=sensors)


class GlitchingEncoders(Sensors):
    """Encoders whose reading jumps by half a turn at step 50."""

    def positions(self, q):
        self.count = getattr(self, "count", 0) + 1
        if self.count == 50:
            raise MeasurementError("a glitch")
        return super().positions(q)


def test_a_reading_no_configuration_has_ends_the_run_with_its_status(case_a):
    res = simulate(case_a.replace(measurement=GlitchingEncoders(case_a.model, encoder_resolution=1e-5)))
    assert res.status == "measurement_failed"
    assert res.message.startswith("at t=0.098 s: measurement: a glitch")
    assert res.t.size == 50 and np.all(np.isfinite(res.q))


def test_encoders_in_a_saturated_run_hold_the_limits():
    setup = run_setup("seed_cases", "C", duration=6.0)
    sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(18), estimator="kalman")
    res = simulate(setup.replace(measurement=sensors), make_strategy("seed"))
    assert res.status == "ok" and res.held.any()
    assert np.all(np.abs(res.u[:-1]) <= res.upper)


@pytest.mark.parametrize("estimator", ["backward_difference", "kalman"])
def test_seventeen_bit_encoders_keep_case_c_at_a_limit_as_often_as_without_noise(estimator):
    """The target is 10 points; measured: 11.22 % of the time ideal, 11.24 % BD, 11.12 % kalman (held to 1 point)."""
    setup = run_setup("seed_cases", "C")

    def at_limit(res):
        return np.any(np.abs(res.u[:-1]) >= res.upper * (1 - 1e-9), axis=1).mean()

    ideal = at_limit(simulate(setup, make_strategy("seed")))
    sensors = Sensors(setup.model, encoder_resolution=resolution_from_bits(17), estimator=estimator)
    noisy = at_limit(simulate(setup.replace(measurement=sensors), make_strategy("seed")))
    assert 0.05 < ideal < 0.2
    assert abs(noisy - ideal) <= 0.01
