"""The naive baseline of ``benchmarks/naive.py`` computes the framework's closed loop.

Case A of the seed, 0.5 s (250 steps): the naive loop (finite-difference Newton,
RK45 plant by ``solve_ivp``) against :func:`reduction.simulate` (analytic Newton,
RK4 plant), with either engine.  Tolerances: servo errors and positions within 1e-8 m, torques within
1e-7 N m.  Why these:

* the plants differ: ``solve_ivp`` may err by up to ``atol + rtol |z|`` ~ 6e-10 m
  per step (``rtol`` 1e-9, positions ~0.6 m), the RK4 step of 2 ms by ~1e-12 m;
  the servo loop damps a position difference instead of accumulating it, so
  1e-8 m leaves an order of magnitude over what RK45 may legally drift per step;
* torques see positions differentiated twice (backward-difference velocity,
  then the backward-Euler acceleration of eq. 7), so a position difference d
  moves them by up to ~``I d / (L h^2)`` ~ 1e4 N m per m of d (I ~ 0.02 kg m^2,
  L = 0.4 m, h = 2 ms); the Newton tolerance (1e-9 on the residual) adds
  ~1e-10 N m.  1e-7 N m covers d up to ~1e-11 m of step-to-step jitter and is
  5e-6 of the peak torque (0.02 N m in the first 0.5 s).

Measured on case A: the loops differ by about 1e-12 m and 1e-10 N m (the same
with 8 RK4 substeps: the difference is RK45's and Newton's tolerance, not
RK4's error).  A wrong residual (a missing ``D c`` term, targets at ``t_{i-1}``) or a wrong
measurement changes the torques by 1e-4 N m or more.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from naive import fd_jacobian, naive_simulate, residual, seed_case  # noqa: E402

from dynamics import CTCStep  # noqa: E402
from reduction import simulate  # noqa: E402

STEPS = 250
SERVO_TOL = 1e-8  # m
TORQUE_TOL = 1e-7  # N m


@pytest.fixture(scope="module")
def case_a():
    return seed_case("A").setup


@pytest.fixture(scope="module")
def naive(case_a):
    kw = case_a
    return naive_simulate(kw.model, kw.servo, kw.q0, kw.y0, h=kw.h, n_steps=STEPS, P=kw.P, D=kw.D)


@pytest.fixture(scope="module", params=["compiled", "python"])
def runs(request, case_a, naive):
    framework = simulate(case_a.replace(duration=STEPS * case_a.h), engine=request.param)
    assert framework.engine == request.param
    return naive, framework


def test_same_time_grid_and_a_real_transient(runs):
    naive, fw = runs
    assert fw.status == "ok"
    np.testing.assert_allclose(naive.t, fw.t, rtol=0, atol=1e-15)
    # the 4 mm / 12 mm initial errors are being corrected: torques far above the tolerance
    assert np.nanmax(np.abs(fw.u_cmd)) > 1e-3
    assert np.abs(fw.servo_error[-1]).max() < 0.5 * np.abs(fw.servo_error[0]).max()


def test_servo_errors_and_positions_agree(runs):
    naive, fw = runs
    np.testing.assert_allclose(naive.servo_error, fw.servo_error, rtol=0, atol=SERVO_TOL)
    np.testing.assert_allclose(naive.q, fw.q, rtol=0, atol=SERVO_TOL)


def test_torques_agree(runs):
    naive, fw = runs
    np.testing.assert_allclose(naive.u[:-1], fw.u_cmd[:-1], rtol=0, atol=TORQUE_TOL)


def test_residual_and_fd_jacobian_match_the_ctc_step(case_a, naive):
    """Same residual as ``CTCStep.residual_jacobian`` to round-off; forward differences close to its Jacobian."""
    kw, fw = case_a, naive
    model, servo = kw.model, kw.servo
    ctc = CTCStep(model, servo, kw.P, kw.D, kw.h)
    k = 100
    q0, y0, t = fw.q[k], (fw.q[k] - fw.q[k - 1]) / kw.h, fw.t[k + 1]
    rng = np.random.default_rng(3)
    y, lam, u = y0 + 0.01 * rng.standard_normal(6), 0.1 * rng.standard_normal(4), 0.01 * rng.standard_normal(2)
    R_ref, J_ref = ctc.residual_jacobian(q0, y0, t, y, lam, u)
    x = np.concatenate([y, lam, u])
    R = residual(model, servo, kw.P, kw.D, kw.h, q0, y0, t, x)
    np.testing.assert_allclose(R, R_ref, rtol=1e-12, atol=1e-9)
    J = fd_jacobian(lambda z: residual(model, servo, kw.P, kw.D, kw.h, q0, y0, t, z), x, R)
    np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-5 * np.abs(J_ref).max())
