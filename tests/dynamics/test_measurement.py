"""What the controller reads: backward-difference and exact velocities, bad kinds."""

import numpy as np
import pytest

import reduction
from dynamics import Measurement
from dynamics.errors import ParameterError

H = 0.002


def trajectory(count=6, seed=3):
    """A sequence of true states ``(q_k, y_k)`` (n = 6), unrelated on purpose."""
    rng = np.random.default_rng(seed)
    return [(rng.normal(0.0, 0.3, 6), rng.normal(0.0, 1.0, 6)) for _ in range(count)]


def read_all(measurement, states):
    """Read every state in turn, the first one flagged ``first``."""
    return [measurement.read(q, y, H, first=k == 0) for k, (q, y) in enumerate(states)]


def test_backward_difference_velocity():
    states = trajectory()
    readings = read_all(Measurement("backward_difference"), states)
    q_first, y_first = readings[0]
    np.testing.assert_array_equal(q_first, states[0][0])
    np.testing.assert_array_equal(y_first, states[0][1])  # the known initial velocity
    for k in range(1, len(states)):
        q_m, y_m = readings[k]
        np.testing.assert_array_equal(q_m, states[k][0])
        np.testing.assert_allclose(y_m, (states[k][0] - states[k - 1][0]) / H, rtol=1e-14, atol=0)


def test_backward_difference_is_the_default():
    states = trajectory()
    for (_, y_default), (_, y_explicit) in zip(
        read_all(Measurement(), states), read_all(Measurement("backward_difference"), states)
    ):
        np.testing.assert_array_equal(y_default, y_explicit)


def test_first_flag_restarts_the_difference():
    """A reused measurement does not difference against the previous run's last position."""
    states = trajectory()
    measurement = Measurement("backward_difference")
    read_all(measurement, states)
    q_m, y_m = measurement.read(*states[0], H, first=True)
    np.testing.assert_array_equal(y_m, states[0][1])


def test_exact_velocity():
    states = trajectory()
    for (q, y), (q_m, y_m) in zip(states, read_all(Measurement("exact"), states)):
        np.testing.assert_array_equal(q_m, q)
        np.testing.assert_array_equal(y_m, y)


@pytest.mark.parametrize("kind", ["forward_difference", "", "Exact"])
def test_unknown_kind_raises_parameter_error_naming_the_quantity(kind):
    with pytest.raises(ParameterError, match=r"^kind: ") as info:
        Measurement(kind)
    assert info.value.quantity == "kind"
    assert "backward_difference" in str(info.value) and "exact" in str(info.value)


class RecordingMeasurement(Measurement):
    """A measurement that keeps what it handed to the controller."""

    def __init__(self, kind):
        super().__init__(kind)
        self.readings = []

    def read(self, q, y, h, first):
        reading = super().read(q, y, h, first)
        self.readings.append(reading)
        return reading


@pytest.mark.parametrize("kind", Measurement.KINDS)
def test_closed_loop_reads_the_plant_through_the_measurement(seed, kind):
    """In ``simulate`` the controller sees ``(q_{i-1} - q_{i-2}) / h`` (or the exact velocity)."""
    measurement = RecordingMeasurement(kind)
    result = reduction.simulate(
        reduction.RunSetup(
            seed.model,
            seed.servo,
            seed.q0,
            seed.y0,
            h=seed.h,
            duration=0.05,
            P=seed.P,
            D=seed.D,
            measurement=measurement,
        )
    )
    assert result.status == "ok", result.message
    assert len(measurement.readings) == result.t.size - 1
    for k, (q_m, y_m) in enumerate(measurement.readings):
        np.testing.assert_array_equal(q_m, result.q[k])
        if kind == "exact" or k == 0:
            np.testing.assert_array_equal(y_m, result.y[k])
        else:
            np.testing.assert_allclose(y_m, (result.q[k] - result.q[k - 1]) / seed.h, rtol=1e-13, atol=1e-15)
