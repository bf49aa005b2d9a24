"""The compiled kernels equal the generic model-interface code they fuse."""

import numpy as np
import pytest

from dynamics import ArctanPath, CTCStep, Plant, PointTracking, two_link_arm
from dynamics.model import ConstrainedModel

Q0 = np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588])


def arm_state(rng, model):
    """A consistent random state of the arm: angles -> natural coordinates."""
    L1, L2 = model.parameters["L1"], model.parameters["L2"]
    th1, th2 = rng.uniform(-np.pi, np.pi, 2)
    w1, w2 = rng.normal(0, 2, 2)
    x2, y2 = L1 * np.cos(th1), L1 * np.sin(th1)
    x3, y3 = x2 + L2 * np.cos(th1 + th2), y2 + L2 * np.sin(th1 + th2)
    q = np.array([0, 0, x2, y2, x3, y3])
    y = np.array([0, 0, -y2 * w1, x2 * w1, -y2 * w1 - (y3 - y2) * (w1 + w2), x2 * w1 + (x3 - x2) * (w1 + w2)])
    return q, y


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_compiled_accelerations_equal_the_generic_ones(rng, gravity):
    model = two_link_arm(m1=0.3, m2=0.15, L1=0.5, L2=0.3, gravity=gravity)
    for _ in range(20):
        q, y = arm_state(rng, model)
        u = rng.normal(0, 0.1, 2)
        fast, lam_fast = model.accelerations(q, y, u)
        ref, lam_ref = ConstrainedModel.accelerations(model, q, y, u)
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lam_fast, lam_ref, rtol=1e-12, atol=1e-12)


def test_compiled_ctc_residual_equals_the_generic_one(rng):
    model = two_link_arm(gravity=9.81)
    ctc = CTCStep(model, PointTracking(6, 2, ArctanPath()), P=25.0, D=10.0, h=0.002)
    for _ in range(20):
        q0, y0 = arm_state(rng, model)
        y, lam, u = y0 + rng.normal(0, 0.1, 6), rng.normal(0, 1, 4), rng.normal(0, 0.1, 2)
        t = rng.uniform(0, 10)
        R_fast, J_fast = ctc._fused_residual(q0, y0, t, y, lam, u)
        R_ref, J_ref = ctc.residual_jacobian(q0, y0, t, y, lam, u)
        np.testing.assert_allclose(R_fast, R_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(J_fast, J_ref, rtol=1e-12, atol=1e-10)
    assert ctc._residual == ctc._fused_residual  # the step uses the kernel


def test_compiled_plant_step_equals_the_python_steps(rng):
    model = two_link_arm()
    for substeps in (1, 3):
        fast, ref = Plant(model, substeps), Plant(model, substeps, compiled=False)
        for _ in range(5):
            q, y = arm_state(rng, model)
            u = rng.normal(0, 0.05, 2)
            for a, b in zip(fast.step(q, y, u, 0.002), ref.step(q, y, u, 0.002)):
                np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
