"""The 10-link chain of ``benchmarks/chain.py`` builds, starts consistent, and runs in the closed loop."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from chain import chain  # noqa: E402

from reduction import simulate  # noqa: E402


@pytest.fixture(scope="module")
def chain10():
    return chain(10)


def test_sizes_and_a_consistent_start(chain10):
    model, servo, q0 = chain10.model, chain10.servo, chain10.q0
    assert (model.n, model.m, model.l, servo.l) == (22, 12, 10, 10)
    assert np.abs(model.constraints(q0)).max() < 1e-12
    # end point 4 mm and 12 mm off the task, every tail bar on its orientation
    np.testing.assert_allclose(servo.value(q0, 0.0), [0.004, 0.012] + [0.0] * 8, atol=1e-12)
    # a fully actuated, well-posed task: [Phi_q; G_q] is square and regular at q0
    J = np.vstack([model.constraint_jacobian(q0), servo.jacobian(q0, 0.0)])
    assert np.linalg.cond(J) < 1e6


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_fifty_steps_track(chain10, engine):
    res = simulate(chain10.replace(duration=50 * chain10.h), engine=engine)
    assert res.status == "ok", res.message
    assert res.engine == engine
    assert res.t.size == 51
    assert np.all(np.isfinite(res.u_cmd[:-1]))
    s = np.abs(res.servo_error)
    assert s[-1, 1] < s[0, 1]  # the 12 mm error is being corrected
    assert s[:, 2:].max() < 1e-4  # tail orientations held (m, L sin of the angle error)
