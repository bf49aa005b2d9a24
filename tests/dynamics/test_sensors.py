"""Encoders and velocity estimators against answers known without them.

Joint angles against an independent trigonometric derivation; the
reconstruction of the coordinates from the angles inverts the forward
kinematics to round-off on every system; the angle residuals' Jacobian
against finite differences; each estimator on signals with a known answer
(a ramp's velocity exactly, a Butterworth's ramp lag equal to its DC group
delay, the Kalman gain against the iterated Riccati recursion, a noise-free
double integrator reproduced exactly).
"""

import numpy as np
import pytest
from scipy.signal import butter, group_delay, sos2tf

import dynamics
from dynamics.errors import MeasurementError, ParameterError
from dynamics.estimators import EstimatorRun, Kalman, LowPass, kalman_gain, make_estimator
from dynamics.joints import angle_residuals, coordinates_from_angles, joint_angles
from dynamics.sensors import Sensors, resolution_from_bits

NAMES = ["two_link", "three_link", "five_bar", "passive_elbow"]


STUDY = {"two_link": "seed_cases", "three_link": "three_link", "five_bar": "five_bar", "passive_elbow": "passive_elbow"}


def configurations(name, rng, count=5):
    """Consistent configurations of a bundled system: its study's start moved along random directions, projected."""
    from bundled import run_setup

    setup = run_setup(STUDY[name])
    model, q0 = setup.model, np.array(setup.q0)
    out = []
    for _ in range(count):
        q = q0 + rng.normal(0, 0.01, q0.size)
        for _ in range(4):  # each projection takes three Gauss-Newton steps
            q, _ = dynamics.project(model, q, np.zeros(q0.size))
        assert np.abs(model.constraints(q)).max() < 1e-13
        out.append(q)
    return model, out


def test_two_link_angles_are_the_bar_angles(rng):
    model, qs = configurations("two_link", rng)
    for q in qs:
        (x1, y1), (x2, y2), (x3, y3) = q.reshape(3, 2)
        a1, a2 = np.arctan2(y2 - y1, x2 - x1), np.arctan2(y3 - y2, x3 - x2)
        rel = np.angle(np.exp(1j * (a2 - a1)))
        np.testing.assert_allclose(joint_angles(model.joints, q), [a1, rel], atol=1e-14)
    assert [j.name for j in model.joints] == ["T1", "T2"]


@pytest.mark.parametrize("name", NAMES)
def test_reconstruction_inverts_the_forward_kinematics_to_round_off(name, rng):
    model, qs = configurations(name, rng)
    joints = [j for j in model.joints if j.measured]
    assert model.m + len(joints) == model.n
    for q in qs:
        theta = joint_angles(joints, q)
        guess = q + rng.normal(0, 2e-3, q.size)  # the last reading is a step away
        q_rec = coordinates_from_angles(model, joints, theta, guess)
        np.testing.assert_allclose(q_rec, q, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_angle_residual_jacobian_against_finite_differences(name, rng):
    model, qs = configurations(name, rng, 2)
    joints = model.joints
    for q in qs:
        theta = joint_angles(joints, q) + rng.normal(0, 0.1, len(joints))
        R, J = angle_residuals(joints, q, theta)
        fd = np.zeros_like(J)
        for i in range(q.size):
            dq = np.zeros(q.size)
            dq[i] = 1e-7
            fd[:, i] = (angle_residuals(joints, q + dq, theta)[0] - angle_residuals(joints, q - dq, theta)[0]) / 2e-7
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_angles_no_nearby_configuration_has_fail_clearly(rng):
    """A glitch of half a turn: the nearest solution of rho = 0 has the opposite angle, and is refused."""
    model, qs = configurations("two_link", rng, 1)
    theta = joint_angles(model.joints, qs[0])
    theta[0] += np.pi
    with pytest.raises(MeasurementError, match="^measurement: .*no configuration near the last one"):
        coordinates_from_angles(model, model.joints, theta, qs[0])


def test_a_system_without_enough_encoders_is_refused():
    arm = dynamics.PlanarSystem("bare")
    base, elbow, end = arm.point("base", fixed=(0, 0)), arm.point("elbow"), arm.point("end")
    b1, b2 = arm.bar(base, elbow, 0.4, 0.2), arm.bar(elbow, end, 0.4, 0.2)
    arm.torque("T1", b1)
    model = arm.build()
    with pytest.raises(ParameterError, match="n - m = 2 measured joints"):
        Sensors(model, encoder_resolution=1e-4)
    arm.encoder("elbow", b2, reaction=b1)
    assert len(Sensors(arm.build(), encoder_resolution=1e-4).joints) == 2


def test_bits_give_the_resolution():
    assert resolution_from_bits(17) == pytest.approx(2 * np.pi / 131072)
    np.testing.assert_allclose(resolution_from_bits([16, 20]), 2 * np.pi / np.array([65536.0, 1048576.0]))
    for bad in (0, 2.5, 41, True):
        with pytest.raises(ParameterError, match="encoder_bits"):
            resolution_from_bits(bad)


def ramp_run(h=0.002, n=3):
    return EstimatorRun(h=h, q0=np.zeros(n), y0=np.full(n, 0.3), model=None)


def test_backward_difference_and_lowpass_reproduce_a_constant_velocity_exactly():
    for est in (make_estimator("backward_difference"), make_estimator("lowpass", cutoff=15.0, order=2)):
        run = ramp_run()
        est.reset(run)
        for k in range(200):
            q_hat, y_hat = est.update(np.full(3, 0.3 * k * run.h))
            np.testing.assert_allclose(y_hat, 0.3, rtol=1e-12, err_msg=est.name)


@pytest.mark.parametrize("order", [1, 2])
def test_lowpass_lags_an_accelerating_signal_by_its_dc_group_delay(order):
    h, a, cutoff = 0.002, 2.0, 10.0
    est = LowPass(cutoff=cutoff, order=order)
    est.reset(EstimatorRun(h=h, q0=np.zeros(1), y0=np.zeros(1), model=None))
    K = 2000
    y_hat = np.array([est.update(np.array([0.5 * a * (k * h) ** 2]))[1][0] for k in range(K)])
    b, den = sos2tf(butter(order, cutoff, fs=1 / h, output="sos"))
    tau = group_delay((b, den), w=[1e-9])[1][0]  # samples, at DC
    # backward difference of a t^2/2 is a (t - h/2); the filter delays that ramp by tau samples
    t_end = (K - 1) * h
    assert y_hat[-1] == pytest.approx(a * (t_end - h / 2 - tau * h), rel=1e-6)


def test_lowpass_parameters_are_checked():
    with pytest.raises(ParameterError, match="cutoff"):
        LowPass(cutoff=-1.0)
    with pytest.raises(ParameterError, match="order"):
        LowPass(order=3)
    with pytest.raises(ParameterError, match="Nyquist"):
        LowPass(cutoff=300.0).check(0.002)
    with pytest.raises(ParameterError, match="unknown"):
        LowPass(bandwidth=3)
    with pytest.raises(ParameterError, match="expected one of"):
        make_estimator("observer")


def test_kalman_gain_is_the_limit_of_the_riccati_recursion():
    h, sa, sp = 0.002, 3.0, 2e-5
    K, P = kalman_gain(h, sa, sp)
    A = np.array([[1.0, h], [0.0, 1.0]])
    B = np.array([[0.5 * h * h], [h]])
    C = np.array([[1.0, 0.0]])
    Q, R = B @ B.T * sa**2, sp**2
    Pk = np.eye(2)
    for _ in range(200000):
        S = (C @ Pk @ C.T)[0, 0] + R
        Pn = A @ (Pk - Pk @ C.T @ C @ Pk / S) @ A.T + Q
        if np.allclose(Pn, Pk, rtol=1e-13, atol=0):
            break
        Pk = Pn
    np.testing.assert_allclose(P, Pk, rtol=1e-8)
    np.testing.assert_allclose(K, (Pk @ C.T)[:, 0] / ((C @ Pk @ C.T)[0, 0] + R), rtol=1e-8)
    assert 0 < K[0] < 1 and K[1] > 0


def test_kalman_reproduces_a_noise_free_double_integrator_exactly():
    h, a = 0.002, np.array([1.5, -0.7])
    est = Kalman(accel_noise=1.0, position_noise=1e-5, positions="filtered", velocity="instant")
    p0, v0 = np.array([0.1, 0.2]), np.array([0.3, -0.1])
    est.reset(EstimatorRun(h=h, q0=p0, y0=v0, model=None))
    for k in range(500):
        t = k * h
        p_hat, v_hat = est.update(p0 + v0 * t + 0.5 * a * t * t)
        np.testing.assert_allclose(v_hat, v0 + a * t, rtol=0, atol=1e-10)
        np.testing.assert_allclose(p_hat, p0 + v0 * t + 0.5 * a * t * t, rtol=0, atol=1e-13)
        est.command(a)


def test_kalman_step_velocity_is_the_backward_difference_on_a_noise_free_double_integrator():
    h, a = 0.002, np.array([1.5, -0.7])
    kal, bd = Kalman(), make_estimator("backward_difference")
    run = EstimatorRun(h=h, q0=np.array([0.1, 0.2]), y0=np.array([0.3, -0.1]), model=None)
    kal.reset(run)
    bd.reset(run)
    for k in range(300):
        t = k * h
        z = run.q0 + run.y0 * t + 0.5 * a * t * t
        (qk, vk), (_, vb) = kal.update(z), bd.update(z)
        np.testing.assert_array_equal(qk, z)  # the measured positions, as given
        np.testing.assert_allclose(vk, vb, rtol=0, atol=1e-10)
        kal.command(a)


def test_kalman_velocity_noise_is_its_predicted_steady_state(rng):
    """On a noisy ramp the estimate's velocity error has the covariance of the error recursion.

    ``e_{k+1} = (I - K C) A e_k - K w_{k+1}`` with ``w ~ N(0, sp^2)``: its steady
    state solves a discrete Lyapunov equation; the backward difference has
    ``sqrt(2) sp / h``.
    """
    from scipy.linalg import solve_discrete_lyapunov

    h, sp, sa = 0.002, 1e-5, 0.5
    kal = Kalman(accel_noise=sa, position_noise=sp, velocity="instant")
    bd = make_estimator("backward_difference")
    run = EstimatorRun(h=h, q0=np.zeros(1), y0=np.full(1, 0.2), model=None)
    kal.reset(run)
    bd.reset(run)
    errors = {"kalman": [], "bd": []}
    for k in range(20000):
        z = np.array([0.2 * k * h]) + rng.normal(0, sp, 1)
        errors["kalman"].append(kal.update(z)[1][0] - 0.2)
        errors["bd"].append(bd.update(z)[1][0] - 0.2)
    rms = {k: np.sqrt(np.mean(np.square(v[1000:]))) for k, v in errors.items()}
    K, _ = kalman_gain(h, sa, sp)
    F = (np.eye(2) - np.outer(K, [1.0, 0.0])) @ np.array([[1.0, h], [0.0, 1.0]])
    sigma = solve_discrete_lyapunov(F, np.outer(K, K) * sp**2)
    assert rms["bd"] == pytest.approx(np.sqrt(2) * sp / h, rel=0.05)
    assert rms["kalman"] == pytest.approx(np.sqrt(sigma[1, 1]), rel=0.1)
    assert rms["kalman"] < 0.2 * rms["bd"]
