"""The offline optimum (reduction.offline): never worse than its start, clearly better than the best
per-step strategy when saturated, bounds exact, the plant linearization right."""

import numpy as np
import pytest

import dynamics
import reduction
from dynamics.errors import ParameterError
from reduction.offline import integrated_squared_error, offline_optimum
from reduction.offline import qp as offline_qp
from reduction.offline.kernels import plant_map
from reduction.registry import make_strategy

H, P, D = 0.002, 25.0, 10.0
DURATION = 7.0  # the arctan's saturated stretch is around t = 5 s
Q0 = np.array([0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588])


@pytest.fixture(scope="module")
def seed():
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=3.0, t_center=5.0, x_center=0.0, y=-0.6)
    servo = dynamics.PointTracking(model.n, model.point_names.index("end"), path)
    return model, servo


def setup_of(seed, limit=np.inf, duration=DURATION, weights=None):
    """The run's setup: the seed's arm and path, the box ``|u| <= limit``."""
    model, servo = seed
    return reduction.RunSetup(model, servo, Q0, h=H, duration=duration, P=P, D=D, limits=limit, weights=weights)


def closed_loop(seed, limit, strategy, duration=DURATION, engine="auto"):
    return reduction.simulate(setup_of(seed, limit, duration), make_strategy(strategy), engine=engine)


@pytest.fixture(scope="module", params=[0.02, 0.04])
def saturated(request, seed):
    """``(limit, qp closed-loop run, offline optimum started from it)``."""
    limit = request.param
    run = closed_loop(seed, limit, "qp")
    model, servo = seed
    opt = offline_optimum(setup_of(seed, limit), run.u[:-1], max_iter=25)
    return limit, run, opt


def test_start_reproduces_the_closed_loop_and_the_optimum_is_never_worse(saturated):
    limit, run, opt = saturated
    assert opt.status in ("converged", "iteration_limit"), opt.message
    assert opt.ise_start == pytest.approx(integrated_squared_error(run.servo_error, H), rel=1e-12)
    assert opt.ise <= opt.ise_start
    assert all(b["ise"] <= a["ise"] for a, b in zip(opt.history, opt.history[1:]))


def test_strictly_better_than_the_best_per_step_strategy(saturated):
    limit, run, opt = saturated
    # measured: 0.11 (0.02 N m) and 0.17 (0.04 N m) of qp's ISE
    assert opt.ise < 0.4 * integrated_squared_error(run.servo_error, H)


def test_bounds_exact_and_the_result_replays(saturated, seed):
    limit, _, opt = saturated
    assert np.all(np.abs(opt.u) <= limit)
    assert np.mean(np.abs(opt.u) == limit) > 0.01  # the optimum uses the box
    model, servo = seed
    x0 = dynamics.project(model, Q0, np.zeros(model.n))
    qs, _ = plant_map(model, 1, H).rollout(*x0, opt.u)
    np.testing.assert_array_equal(qs, opt.q)
    np.testing.assert_array_equal(servo.errors(qs, opt.t), opt.servo_error)
    assert opt.ise == integrated_squared_error(opt.servo_error, H)


def test_replay_is_the_plant_of_the_closed_loop(seed):
    run = closed_loop(seed, 0.03, "seed", duration=1.0, engine="python")  # the same plant kernel, to the bit
    model, _ = seed
    plant = dynamics.Plant(model)
    q, y = run.q[0], run.y[0]
    for k in range(run.t.size - 1):
        q, y = plant.step(q, y, run.u[k], H)
    qs, _ = plant_map(model, 1, H).rollout(run.q[0], run.y[0], run.u[:-1])
    np.testing.assert_array_equal(qs[-1], q)
    np.testing.assert_array_equal(qs, run.q)


@pytest.mark.parametrize("substeps", [1, 2])
def test_linearization_matches_finite_differences_of_the_plant_map(seed, substeps):
    model, servo = seed
    x0 = dynamics.project(model, Q0, np.zeros(model.n))
    k = np.arange(150)[:, None]
    U = 0.04 * np.sin(0.05 * k + np.array([0.0, 1.0]))
    t = np.arange(151) * H
    exact, fd = plant_map(model, substeps, H), plant_map(model, substeps, H, analytic=False)
    qs, ys = exact.rollout(*x0, U)
    Ca, Aa, Ba = exact.linearize(qs, ys, U, servo, t)
    Cf, Af, Bf = fd.linearize(qs, ys, U, servo, t)
    assert np.abs(Aa - Af).max() < 1e-7 * np.abs(Aa).max()
    assert np.abs(Ba - Bf).max() < 1e-6 * np.abs(Ba).max()
    np.testing.assert_allclose(Ca, Cf, atol=1e-12)


def test_tangent_basis_is_an_orthonormal_basis_of_the_svd_null_space(seed, rng):
    from reduction.offline.tangent import basis

    model, _ = seed
    for _ in range(5):
        q, y = dynamics.project(model, Q0 + 0.1 * rng.standard_normal(model.n), rng.standard_normal(model.n))
        Phi = model.constraint_jacobian(q)
        Ry = np.stack([model.constraint_hessian_product(q, e) @ y for e in np.eye(model.m)])
        C = np.block([[Phi, np.zeros_like(Phi)], [Ry, Phi]])
        T = basis(np.ascontiguousarray(Phi), np.ascontiguousarray(Ry))
        N_svd = np.linalg.svd(C)[2][2 * model.m :].T
        np.testing.assert_allclose(T.T @ T, np.eye(T.shape[1]), atol=1e-14)
        assert np.abs(C @ T).max() < 1e-13 * np.abs(C).max()
        np.testing.assert_allclose(T @ T.T, N_svd @ N_svd.T, atol=1e-13)  # the same subspace


def test_linear_model_predicts_a_small_torque_change(seed, rng):
    """z_{k+1} = Az z_k + Bz du_k in tangent coordinates reproduces the plant's response to first order."""
    model, servo = seed
    x0 = dynamics.project(model, Q0, np.zeros(model.n))
    U = 0.04 * np.cos(0.03 * np.arange(300)[:, None] + np.array([0.0, 2.0]))
    fmap = plant_map(model, 1, H)
    qs, ys = fmap.rollout(*x0, U)
    C, Az, Bz = fmap.linearize(qs, ys, U, servo, np.arange(301) * H)
    T = fmap.tangent_bases(qs, ys)
    assert T.shape == (301, 2 * model.n, 2 * (model.n - model.m))
    np.testing.assert_allclose(np.einsum("kij,kil->kjl", T, T), np.broadcast_to(np.eye(4), (301, 4, 4)), atol=1e-12)
    dU = 1e-5 * rng.standard_normal(U.shape)
    q2, y2 = fmap.rollout(*x0, U + dU)
    z = np.zeros(4)
    worst = size = 0.0
    for k in range(300):
        z = Az[k] @ z + Bz[k] @ dU[k]
        dx = np.concatenate([q2[k + 1] - qs[k + 1], y2[k + 1] - ys[k + 1]])
        worst, size = max(worst, np.abs(T[k + 1] @ z - dx).max()), max(size, np.abs(dx).max())
        ds = servo.errors(q2[k + 1 : k + 2], np.array([(k + 1) * H])) - servo.errors(
            qs[k + 1 : k + 2], np.array([(k + 1) * H])
        )
        assert np.abs(C[k] @ z - ds[0]).max() < 1e-4 * size + 1e-12
    assert worst < 1e-4 * size


def test_no_limit_is_no_worse_than_case_A(seed):
    model, servo = seed
    run = reduction.simulate(setup_of(seed, duration=2.0))
    opt = offline_optimum(setup_of(seed, np.inf), run.u[:-1], max_iter=4)
    assert opt.ise <= integrated_squared_error(run.servo_error, H)
    assert opt.ise < opt.ise_start  # something found within four QPs


def test_weights_enter_the_cost(seed):
    model, servo = seed
    run = closed_loop(seed, 0.02, "seed", duration=6.0)
    w = np.array([1.0, 5.0])
    opt = offline_optimum(setup_of(seed, 0.02, weights=w), run.u[:-1], max_iter=3)
    assert opt.ise_start == pytest.approx(integrated_squared_error(run.servo_error, H, w), rel=1e-12)
    assert opt.ise < opt.ise_start


def test_start_outside_the_box_is_clipped(seed):
    model, servo = seed
    run = closed_loop(seed, np.inf, "none", duration=0.5)
    opt = offline_optimum(setup_of(seed, 0.01), run.u[:-1], max_iter=0)
    assert np.all(np.abs(opt.u) <= 0.01)
    assert opt.status == "iteration_limit" and opt.iterations == 0


def test_numerical_failures_give_a_status_not_an_exception(seed, monkeypatch):
    model, servo = seed
    U = np.zeros((100, 2))
    bad = U.copy()
    bad[3, 1] = np.nan
    out = offline_optimum(setup_of(seed, 0.04), bad)
    assert out.status == "start_failed" and "finite" in out.message
    out = offline_optimum(setup_of(seed), np.full((100, 2), 1e200))
    assert out.status == "start_failed"

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("singular KKT matrix")

    monkeypatch.setattr(offline_qp, "solve", broken)
    out = offline_optimum(setup_of(seed, 0.04), U)
    assert out.status == "failed" and "singular KKT" in out.message
    np.testing.assert_array_equal(out.u, U)
    assert out.ise == out.ise_start

    monkeypatch.setattr(offline_qp, "solve", lambda *a, **k: (None, "NumericalError"))
    out = offline_optimum(setup_of(seed, 0.04), U)
    assert out.status == "qp_failed" and "NumericalError" in out.message and out.iterations == 3


def test_bad_arguments_are_refused(seed):
    model, servo = seed
    with pytest.raises(ParameterError, match="u_start"):
        offline_optimum(setup_of(seed), np.zeros((10, 3)))
    with pytest.raises(ParameterError, match="backend"):
        offline_optimum(setup_of(seed), np.zeros((10, 2)), backend="gurobi")


def test_osqp_backend_agrees_on_a_short_run(seed):
    model, servo = seed
    # 0.4 s: OSQP (ADMM) is slow on the chain of near-identity Az blocks the continuous tangent basis gives
    # (measured on the first QP of the 0.6 s run: 7.2 s, against 0.45 s with the former SVD basis)
    run = closed_loop(seed, 0.02, "qp", duration=0.4)
    kw = dict(max_iter=2)
    a = offline_optimum(setup_of(seed, 0.02), run.u[:-1], backend="clarabel", **kw)
    b = offline_optimum(setup_of(seed, 0.02), run.u[:-1], backend="osqp", **kw)
    assert a.ise < a.ise_start and b.ise < b.ise_start
    assert b.ise == pytest.approx(a.ise, rel=1e-2)
