"""Finite-difference checks of every analytic Jacobian the CTC step uses.

Central differences with step ``EPS``; errors are compared row by row with
the row's largest entry, so a small missing term (say ``h d(H u)/dq`` next
to ``M / h``) is still seen.
"""

import numpy as np
import pytest

import dynamics

EPS = 1e-6
RTOL = 1e-6
N, M_CONSTRAINTS, L = 6, 4, 2
P, D, H_STEP = 25.0, 10.0, 0.002


def central_difference(f, x, eps=EPS):
    """Jacobian ``df/dx`` (k, len(x)) of ``f`` at ``x`` by central differences."""
    columns = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = eps
        columns.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * eps))
    return np.stack(columns, axis=-1)


def assert_rows_close(actual, expected, rtol=RTOL, label=""):
    """``|actual_ij - expected_ij| <= rtol * max_j |expected_ij|`` for every row i (plus a tiny floor)."""
    actual, expected = np.atleast_2d(actual), np.atleast_2d(expected)
    assert actual.shape == expected.shape, (label, actual.shape, expected.shape)
    row_scale = np.max(np.abs(expected), axis=1, keepdims=True)
    floor = 1e-10 * max(1.0, np.max(np.abs(expected)))
    error = np.abs(actual - expected)
    bad = error > rtol * row_scale + floor
    assert not bad.any(), (
        f"{label}: {bad.sum()} entries off, worst row {np.argmax(np.max(error - rtol * row_scale, axis=1))}, "
        f"max error {error.max():.3g}\nanalytic=\n{actual}\nfinite difference=\n{expected}"
    )


@pytest.fixture(params=[(0.2, 0.2, 0.4, 0.4, 0.0), (0.5, 0.15, 0.3, 0.55, 9.81)], ids=["seed", "unequal+gravity"])
def model(request):
    m1, m2, L1, L2, g = request.param
    return dynamics.two_link_arm(m1=m1, m2=m2, L1=L1, L2=L2, gravity=g)


@pytest.fixture
def rng():
    return np.random.default_rng(2024)


def random_points(rng, count=5):
    """Arbitrary (not necessarily consistent) q, y (n,) and u (l,), lam (m,)."""
    for _ in range(count):
        yield (
            rng.normal(0.0, 0.4, N),
            rng.normal(0.0, 1.0, N),
            rng.normal(0.0, 0.1, L),
            rng.normal(0.0, 1.0, M_CONSTRAINTS),
        )


def test_constraint_jacobian(model, rng):
    for q, _, _, _ in random_points(rng):
        assert_rows_close(model.constraint_jacobian(q), central_difference(model.constraints, q), label="Phi_q")


def test_constraint_hessian_product(model, rng):
    for q, _, _, lam in random_points(rng):
        fd = central_difference(lambda x: model.constraint_jacobian(x).T @ lam, q)
        assert_rows_close(model.constraint_hessian_product(q, lam), fd, label="d(Phi_q^T lam)/dq")


def test_constraint_velocity_term(model, rng):
    """``(d Phi_q / dt) y`` is the derivative of ``Phi_q`` along ``y``, times ``y``."""
    for q, y, _, _ in random_points(rng):
        Phi_q_dot = (model.constraint_jacobian(q + EPS * y) - model.constraint_jacobian(q - EPS * y)) / (2 * EPS)
        assert_rows_close(model.constraint_velocity_term(q, y), Phi_q_dot @ y, label="Phi_q' y")


def test_input_matrix_jacobian(model, rng):
    for q, _, u, _ in random_points(rng):
        fd = central_difference(lambda x: model.input_matrix(x) @ u, q)
        assert_rows_close(model.input_matrix_jacobian(q, u), fd, label="d(H u)/dq")


def test_forces_jacobian(model, rng):
    for q, y, _, _ in random_points(rng, 2):
        F_q, F_y = model.forces_jacobian(q, y)
        assert_rows_close(F_q, central_difference(lambda x: model.forces(x, y), q), label="dF/dq")
        assert_rows_close(F_y, central_difference(lambda v: model.forces(q, v), y), label="dF/dy")


@pytest.fixture
def ctc(model):
    servo = dynamics.PointTracking(N, 2, dynamics.ArctanPath())
    return dynamics.CTCStep(model, servo, P, D, H_STEP)


def test_ctc_residual_jacobian(ctc, rng):
    """``J = dR/d[y, lam, u]`` of the full step, at random arguments."""
    for t in (0.3, 4.9, 5.02):
        q0, y0, u, lam = next(random_points(rng, 1))
        y = y0 + rng.normal(0.0, 0.5, N)
        lam = lam * 10.0  # make h d(Phi_q^T lam)/dq visible next to M/h

        def R(x):
            return ctc.residual_jacobian(
                q0, y0, t, x[:N], x[N : N + M_CONSTRAINTS], x[N + M_CONSTRAINTS :], jacobian=False
            )[0]

        x = np.concatenate([y, lam, u])
        R_at, J = ctc.residual_jacobian(q0, y0, t, y, lam, u)
        np.testing.assert_array_equal(R_at, R(x))
        assert_rows_close(J, central_difference(R, x), label=f"CTC Newton Jacobian at t={t}")


def consistent_state(model, rng):
    """A state on ``phi = 0``, ``Phi_q y = 0`` near the seed's q0."""
    q0 = np.array([0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588])
    return dynamics.project(model, q0 + rng.normal(0.0, 0.02, N), rng.normal(0.0, 0.3, N))


def test_servo_sensitivity(ctc, rng):
    """``B = d r_s/du``: FD of the servo residual with eqs. 4-6 re-solved for each u."""
    n_m = N + M_CONSTRAINTS
    accurate = dynamics.CTCStep(ctc.model, ctc.servo, P, D, H_STEP, tol=1e-10)
    all_held, no_rows = np.ones(L, dtype=bool), np.zeros((0, L))
    for t in (0.5, 5.0):
        q0, y0 = consistent_state(ctc.model, rng)
        step = accurate.solve(q0, y0, t)
        assert step.converged, step.message
        B = ctc.servo_sensitivity(q0, y0, t, step)
        assert B.shape == (L, L)

        def r_s(u):
            forward = accurate.solve(q0, y0, t, (step.y, step.lam, step.u), all_held, u, no_rows)
            assert forward.converged, forward.message
            np.testing.assert_array_equal(forward.u, u)
            R, _ = accurate.residual_jacobian(q0, y0, t, forward.y, forward.lam, forward.u, jacobian=False)
            return R[n_m:]

        B_fd = central_difference(r_s, step.u, eps=1e-4)
        assert_rows_close(B, B_fd, label=f"B at t={t}")
        # at u* every servo row holds, so r_s(u*) = 0
        assert np.max(np.abs(r_s(step.u))) < 1e-9


PATHS = [
    dynamics.ArctanPath(),
    dynamics.ArctanPath(width=0.3, speed=1.3, t_center=2.0, x_center=0.1, y=-0.5),
    dynamics.QuinticPath(),
    dynamics.SinusoidPath(amplitude=(0.1, 0.05), phase=(0.3, 1.0)),
]


@pytest.mark.parametrize("path", PATHS, ids=lambda p: type(p).__name__)
def test_path_derivatives(path):
    """``r_d'`` and ``r_d''`` of every reference path against central differences in t."""
    eps = 1e-5
    for t in (0.3, 1.7, 2.5, 3.9, 4.99, 6.0):
        r, r_d, r_dd = path.evaluate(t)
        r_plus, r_d_plus, _ = path.evaluate(t + eps)
        r_minus, r_d_minus, _ = path.evaluate(t - eps)
        np.testing.assert_allclose(r_d, (r_plus - r_minus) / (2 * eps), rtol=0, atol=1e-8, err_msg=f"r_d' at t={t}")
        np.testing.assert_allclose(
            r_dd, (r_d_plus - r_d_minus) / (2 * eps), rtol=0, atol=1e-8, err_msg=f"r_d'' at t={t}"
        )


def test_point_tracking_terms(rng):
    """``G_q`` is d phi_s/dq; ``terms`` agrees with ``value``, ``velocity_term``, ``bias`` (cache included)."""
    servo = dynamics.PointTracking(N, 2, dynamics.ArctanPath())
    for t in (4.0, 5.1, 4.0):  # revisiting a time exercises the per-t cache
        q, y, _, _ = next(random_points(rng, 1))
        assert_rows_close(servo.jacobian(q, t), central_difference(lambda x: servo.value(x, t), q), label="G_q")
        phi_s, c, bias = servo.terms(q, t)
        np.testing.assert_array_equal(phi_s, servo.value(q, t))
        np.testing.assert_array_equal(c, servo.velocity_term(t))
        np.testing.assert_array_equal(bias, servo.bias(q, y, t))
        c_fd = (servo.value(q, t + 1e-6) - servo.value(q, t - 1e-6)) / 2e-6
        np.testing.assert_allclose(c, c_fd, rtol=0, atol=1e-8)


#: Friction whose smooth Coulomb part is curved at the random points' joint rates (a few rad/s).
FRICTION = dynamics.Friction(viscous=0.05, coulomb=0.2, smoothing=2.0, compensated=True)


@pytest.mark.parametrize("form", ["generic", "compiled"])
def test_ctc_residual_jacobian_with_friction(model, rng, form):
    """With compensated friction ``tau(H(q)^T y)``, ``q = q0 + h y``, in R5: J against FD, both forms."""
    servo = dynamics.PointTracking(N, 2, dynamics.ArctanPath())
    ctc = dynamics.CTCStep(model, servo, P, D, H_STEP, friction=FRICTION)
    plain = dynamics.CTCStep(model, servo, P, D, H_STEP)
    residual = ctc.residual_jacobian if form == "generic" else ctc._fused_residual
    for t in (0.3, 5.02):
        q0, y0, u, lam = next(random_points(rng, 1))
        y = y0 + rng.normal(0.0, 0.5, N)

        def R(x):
            return residual(q0, y0, t, x[:N], x[N : N + M_CONSTRAINTS], x[N + M_CONSTRAINTS :], jacobian=False)[0]

        x = np.concatenate([y, lam, u])
        R_at, J = residual(q0, y0, t, y, lam, u)
        assert_rows_close(J, central_difference(R, x), label=f"{form} CTC Jacobian with friction at t={t}")
        # the friction term is there: R5 grows by H tau(H^T y), and its Jacobian is not the plain one
        q = q0 + H_STEP * y
        H = model.input_matrix(q)
        R_plain, J_plain = plain.residual_jacobian(q0, y0, t, y, lam, u)
        np.testing.assert_allclose(R_at[:N] - R_plain[:N], H @ FRICTION.torques(H.T @ y), rtol=1e-9, atol=1e-12)
        assert np.abs(J - J_plain).max() > 1e-3 * np.abs(J_plain[:N, :N]).max()


def test_servo_sensitivity_with_friction(model, rng):
    """``B`` of a compensating step: FD of the servo residual with eqs. 4-6 (friction in them) re-solved."""
    n_m = N + M_CONSTRAINTS
    servo = dynamics.PointTracking(N, 2, dynamics.ArctanPath())
    accurate = dynamics.CTCStep(model, servo, P, D, H_STEP, tol=1e-10, friction=FRICTION)
    all_held, no_rows = np.ones(L, dtype=bool), np.zeros((0, L))
    q0, y0 = consistent_state(model, rng)
    step = accurate.solve(q0, y0, 5.0)
    assert step.converged, step.message
    B = accurate.servo_sensitivity(q0, y0, 5.0, step)

    def r_s(u):
        forward = accurate.solve(q0, y0, 5.0, (step.y, step.lam, step.u), all_held, u, no_rows)
        assert forward.converged, forward.message
        return accurate.residual_jacobian(q0, y0, 5.0, forward.y, forward.lam, forward.u, jacobian=False)[0][n_m:]

    assert_rows_close(B, central_difference(r_s, step.u, eps=1e-4), label="B with friction")
