"""The parts of a closed loop a scenario's spec makes: the measurement, the actuator, the friction.

Each is built under :func:`~studies.spec.spec_field` of its table, so a value
the layers below refuse names the spec's field (``actuator.rate_limit: ...``).
"""

from __future__ import annotations

from dynamics import Friction, Measurement
from dynamics.actuator import Actuator

from .spec import spec_field


def actuator_of(scenario, l=None):
    """The :class:`~dynamics.actuator.Actuator` of a scenario (checked for ``l`` inputs if given), or None."""
    spec = scenario.actuator
    if spec is None:
        return None
    with spec_field("actuator"):
        actuator = Actuator(spec.delay_steps, spec.rate_limit, spec.time_constant, spec.known)
        if l is not None:
            actuator.check(l, scenario.h)
    return actuator


def measurement_of(m, model):
    """The :class:`~dynamics.plant.Measurement` of a spec, or :class:`~dynamics.sensors.Sensors` with encoders."""
    if not m.uses_sensors:
        return Measurement(m.kind, m.noise, m.quantization, m.seed)
    from dynamics.sensors import Sensors, resolution_from_bits

    if m.encoder_bits is not None:
        resolution = resolution_from_bits(m.encoder_bits)
    else:
        resolution = m.encoder_resolution
    return Sensors(
        model,
        encoder_resolution=resolution,
        encoder_noise=m.encoder_noise,
        noise=m.noise,
        quantization=m.quantization,
        seed=m.seed,
        estimator=m.estimator or "backward_difference",
        estimator_params=dict(m.estimator_params),
    )


def friction_of(plant_spec, plant, q0, h):
    """The :class:`~dynamics.friction.Friction` of ``[plant.friction]`` (None if unset), checked on the plant."""
    if plant_spec.friction is None:
        return None
    with spec_field("plant.friction"):
        friction = Friction(**plant_spec.friction.model_dump())
        friction.check(plant, q0, h / plant_spec.substeps)
    return friction
