"""The compiled encoders and estimators (dynamics/compiled/sensing.py) against the Python reference.

Joint angles, the reconstruction residual and Jacobian, Newton's
reconstruction and its failures against :mod:`dynamics.joints`; a reading
step by step against :meth:`dynamics.sensors.Sensors.read` for each built-in
estimator, commanded accelerations included; the noise drawn at once equal
to the Python loop's draws step by step.
"""

import numpy as np
import pytest
from bundled import run_setup

import dynamics
from dynamics.compiled import model_data, sensing, sensing_data
from dynamics.joints import (
    HALF_TURN,
    ReconstructionError,
    angle_residuals,
    coordinates_from_angles,
    joint_angles,
    reconstruction_message,
)
from dynamics.sensors import Sensors, resolution_from_bits

STUDIES = ["seed_cases", "three_link", "five_bar", "passive_elbow"]


def configurations(study, rng, count=4):
    """The study's model and consistent configurations near its start (projected random moves)."""
    setup = run_setup(study)
    model, q0 = setup.model, np.array(setup.q0)
    out = []
    for _ in range(count):
        q = q0 + rng.normal(0, 0.01, q0.size)
        for _ in range(4):
            q, _ = dynamics.project(model, q, np.zeros(q0.size))
        out.append(q)
    return model, out


def packed(model, **kw):
    """A Sensors on ``model`` with encoders, packed: ``(joints, record, work, model data)``."""
    sensors = Sensors(model, encoder_resolution=0.0, **kw)
    record, work, data = sensing_data(sensors, model, 0.002, (np.zeros(model.n), np.zeros(model.n)), 3)
    return sensors.joints, record, work, data


@pytest.mark.parametrize("study", STUDIES)
def test_angles_residuals_and_jacobian_are_the_python_ones(study, rng):
    model, qs = configurations(study, rng)
    joints, rec, work, data = packed(model)
    theta = np.empty(len(joints))
    F, Jac = np.empty(model.n), np.empty((model.n, model.n))
    for q in qs:
        sensing.joint_angles(rec.bar, rec.reaction, q, theta)
        np.testing.assert_allclose(theta, joint_angles(joints, q), rtol=0, atol=1e-15)
        meas = theta + rng.normal(0, 0.05, theta.size)  # off the configuration: residuals not zero
        sin_t, cos_t = np.sin(meas), np.cos(meas)
        sensing.reconstruction_residual(data, rec.bar, rec.reaction, q, sin_t, cos_t, F, work.proj[0])
        sensing.reconstruction_jacobian(rec.bar, rec.reaction, q, sin_t, cos_t, work.proj[0], Jac)
        R, J = angle_residuals(joints, q, meas)
        np.testing.assert_allclose(F, np.concatenate([model.constraints(q), R]), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Jac, np.vstack([model.constraint_jacobian(q), J]), rtol=0, atol=1e-15)
        assert np.abs(R).max() > 1e-4


@pytest.mark.parametrize("study", STUDIES)
def test_reconstruction_is_the_python_newton(study, rng):
    model, qs = configurations(study, rng)
    joints, rec, work, data = packed(model)
    for q in qs:
        theta = joint_angles(joints, q) + rng.normal(0, 1e-3, len(joints))
        guess = q + rng.normal(0, 1e-3, q.size)
        ref = coordinates_from_angles(model, joints, theta, guess)
        got = guess.copy()
        assert sensing.reconstruct(data, rec.bar, rec.reaction, theta, got, work) == 0
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
        assert np.abs(got - guess).max() > 1e-5  # Newton moved


def test_a_half_turn_fails_alike_with_the_same_words(rng):
    """``rho = 0`` also at ``theta + pi``: Newton converges at once to the old configuration, whose angle misses."""
    model, (q, *_) = configurations("seed_cases", rng)
    joints, rec, work, data = packed(model)
    theta = joint_angles(joints, q) + np.array([np.pi, 0.0])
    with pytest.raises(ReconstructionError) as info:
        coordinates_from_angles(model, joints, theta, q)
    code = sensing.reconstruct(data, rec.bar, rec.reaction, theta, q.copy(), work)
    assert code == HALF_TURN
    assert str(info.value) == f"measurement: {reconstruction_message(code, theta)}"


def test_noise_drawn_at_once_is_the_noise_drawn_step_by_step():
    """``normal(0, s, (K, J))`` is K draws of J from one generator: the compiled loop's noise is the Python one's."""
    at_once = np.random.default_rng(5).normal(0.0, 1e-5, (40, 3))
    rng = np.random.default_rng(5)
    np.testing.assert_array_equal(at_once, np.stack([rng.normal(0.0, 1e-5, 3) for _ in range(40)]))


ESTIMATORS = [
    ("backward_difference", {}),
    ("lowpass", {"cutoff": 30.0, "order": 1}),
    ("lowpass", {}),
    ("kalman", {}),
    ("kalman", {"positions": "filtered", "velocity": "instant"}),
]


@pytest.mark.parametrize("name, params", ESTIMATORS, ids=[f"{n}{p}" for n, p in ESTIMATORS])
@pytest.mark.parametrize("encoders", [False, True], ids=["coordinates", "encoders"])
def test_a_reading_step_by_step_is_the_python_one(name, params, encoders, rng):
    """Along a moving configuration, with noise, quantization and commanded accelerations: each reading alike."""
    setup = run_setup("five_bar")
    model, h, K = setup.model, 0.002, 60
    q0 = np.array(setup.q0)
    kw = dict(encoder_resolution=resolution_from_bits(14), encoder_noise=1e-4) if encoders else dict(noise=1e-5)
    sensors = Sensors(model, seed=3, estimator=name, estimator_params=params, **kw)
    direction = rng.normal(0, 1, q0.size)
    qs, ys = [], []
    for k in range(K):  # a smooth motion, projected onto the constraints
        q, y = dynamics.project(model, q0 + 0.02 * np.sin(3 * k * h) * direction, 0.06 * np.cos(3 * k * h) * direction)
        qs.append(q)
        ys.append(y)
    accel = rng.normal(0, 0.5, (K, q0.size))
    sensors.reset()
    rec, work, data = sensing_data(sensors, model, h, (qs[0], ys[0]), K)
    sensors.reset()
    qm, ym = np.empty(model.n), np.empty(model.n)
    for k in range(K):
        q_ref, y_ref = sensors.read(qs[k], ys[k], h, first=k == 0)
        assert sensing.read(qs[k], ys[k], k, h, rec, data, work, qm, ym) == 0
        np.testing.assert_allclose(qm, q_ref, rtol=0, atol=1e-12, err_msg=f"q at {k}")
        np.testing.assert_allclose(ym, y_ref, rtol=0, atol=1e-9, err_msg=f"y at {k}")
        sensors.command(accel[k])
        sensing.command(ym, ym + h * accel[k], h, work)
    assert np.abs(ym - ys[-1]).max() > 1e-6  # an estimate, not the true velocity


def test_model_data_of_the_sensors_is_their_own_model():
    """A Sensors reads and reconstructs by its own model; a plain Measurement by the controller's."""
    setup = run_setup("passive_elbow")
    sensors = Sensors(setup.model, encoder_resolution=1e-5)
    _, _, data = sensing_data(sensors, None, 0.002, (np.array(setup.q0), np.zeros(setup.model.n)), 2)
    for a, b in zip(data, model_data(setup.model), strict=True):
        np.testing.assert_array_equal(a, b)
