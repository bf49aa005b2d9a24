"""The Riccati interior-point backend of the offline optimum's QP (reduction.offline.riccati): the same
solution as Clarabel on the sparse form and as a dense solve built here, the box kept, the same bound."""

import numpy as np
import pytest

import dynamics
import reduction
from reduction.offline import offline_optimum
from reduction.offline import optimum as offline
from reduction.offline import qp as offline_qp
from reduction.offline.kernels import plant_map
from reduction.registry import make_strategy

H = 0.002
Q0 = np.array([0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588])
RHO = 2.0 * offline_qp.REGULARIZATION


def random_qp(rng, N=30, r=4, l=2, l_s=2):
    """A QP of the offline optimum's form with random stage data (scaled as the seed case's)."""
    Az = np.eye(r) + 0.1 * rng.standard_normal((N, r, r))
    Bz = 0.3 * rng.standard_normal((N, r, l))
    C = rng.standard_normal((N, l_s, r))
    s = rng.standard_normal((N, l_s))
    return offline_qp.assemble(Az, Bz, C, s, np.array([1.0, 2.0]), 0.01, np.array([0.5, 2.0]), 1.0)


def random_box(rng, qp, lo_zero=0.0):
    """``(lo, hi)`` (N l,) around 0; a share ``lo_zero`` of them with a bound at 0 (a torque on its limit)."""
    n = qp.N * qp.l
    lo, hi = -rng.uniform(0.05, 1.0, n), rng.uniform(0.05, 1.0, n)
    at = rng.random(n) < lo_zero
    lo[at & (rng.random(n) < 0.5)] = 0.0
    hi[at & (lo != 0.0)] = 0.0
    return lo, hi


def dense_form(qp):
    """``(Hred, gred, G)``: the cost ``1/2 v^T Hred v + gred^T v`` of the stacked ``v`` and ``z = G v``.

    Built by composing the dynamics step by step with dense matrices: independent of the Riccati code.
    """
    N, r, l = qp.N, qp.r, qp.l
    G = np.zeros((N + 1, r, N * l))
    for k in range(N):
        G[k + 1] = qp.Az[k] @ G[k]
        G[k + 1][:, k * l : (k + 1) * l] += qp.Bs[k]
    Hred = RHO * np.eye(N * l) + sum(G[k + 1].T @ qp.Hz[k] @ G[k + 1] for k in range(N))
    gred = sum(G[k + 1].T @ qp.gz[k] for k in range(N))
    return Hred, gred, G


def natural_residual(Hred, gred, v, lo, hi):
    """``max |v - clip(v - grad, lo, hi)|``: zero exactly at the box-constrained minimiser."""
    grad = Hred @ v + gred
    return np.abs(v - np.clip(v - grad, lo, hi)).max()


def active(v, lo, hi, atol=1e-7):
    return (np.abs(v - lo) < atol) | (np.abs(hi - v) < atol)


@pytest.mark.parametrize("lo_zero", [0.0, 0.3])
def test_random_lq_problems_agree_with_clarabel_and_a_dense_solve(rng, lo_zero):
    for _ in range(4):
        qp = random_qp(rng)
        lo, hi = random_box(rng, qp, lo_zero)
        x, status = offline_qp.solve(qp, lo, hi, "riccati")
        ref, ref_status = offline_qp.solve(qp, lo, hi, "clarabel", tol=1e-12)
        assert status == "Solved" and ref_status == "Solved"
        Hred, gred, G = dense_form(qp)
        v, v_ref = qp.v(x).ravel(), qp.v(ref).ravel()
        scale = np.abs(gred).max()
        assert natural_residual(Hred, gred, v, lo, hi) < 1e-7 * scale
        assert natural_residual(Hred, gred, v_ref, lo, hi) < 1e-7 * scale
        assert np.all(active(v, lo, hi) == active(v_ref, lo, hi))
        assert active(v, lo, hi).any() and not active(v, lo, hi).all()
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-6)
        assert qp.model_change(x) == pytest.approx(qp.model_change(ref), rel=1e-9)
        # the states are the rollout of the inputs: the sparse equality rows hold
        assert np.abs(qp.Aeq @ x).max() < 1e-12 * max(1.0, np.abs(x).max())
        np.testing.assert_allclose(x.reshape(qp.N, -1)[:, qp.l :], (G[1:] @ v), rtol=0, atol=1e-12)


def test_the_box_holds_strictly(rng):
    qp = random_qp(rng, N=60)
    lo, hi = random_box(rng, qp, lo_zero=0.5)
    v = qp.v(offline_qp.solve(qp, lo, hi, "riccati")[0]).ravel()
    assert np.all(v > lo) and np.all(v < hi)  # interior point: inside, the offline optimum snaps onto it


def test_a_wide_box_gives_the_unconstrained_minimiser(rng):
    qp = random_qp(rng, N=20)
    Hred, gred, _ = dense_form(qp)
    v_star = np.linalg.solve(Hred, -gred)
    big = 10.0 * np.abs(v_star).max()
    x, status = offline_qp.solve(qp, np.full(v_star.size, -big), np.full(v_star.size, big), "riccati")
    assert status == "Solved"
    np.testing.assert_allclose(qp.v(x).ravel(), v_star, rtol=0, atol=1e-8 * np.abs(v_star).max())


def test_model_change_is_the_sparse_objective(rng):
    qp = random_qp(rng, N=15)
    x = rng.standard_normal(qp.N * (qp.l + qp.r))
    sparse = qp.c @ x + 0.5 * x @ (qp.P @ x) - offline_qp.REGULARIZATION * np.sum(x[qp.iv] ** 2)
    assert qp.model_change(x) == pytest.approx(sparse, rel=1e-12)


def test_an_empty_box_or_an_indefinite_cost_gives_no_solution(rng):
    qp = random_qp(rng, N=10)
    lo, hi = random_box(rng, qp)
    hi[3] = lo[3]
    assert offline_qp.solve(qp, lo, hi, "riccati") == (None, "EmptyBox")
    bad = offline_qp.RunQP(qp.Az, qp.Bs, -1e6 * np.broadcast_to(np.eye(qp.r), qp.Hz.shape).copy(), qp.gz)
    x, status = offline_qp.solve(bad, *random_box(rng, qp), "riccati")
    assert x is None and status == "NumericalError"


# --- the seed case ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seed_setup():
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=3.0, t_center=2.0, x_center=0.0, y=-0.6)
    servo = dynamics.PointTracking(model.n, model.point_names.index("end"), path)
    setup = reduction.RunSetup(model, servo, Q0, h=H, duration=3.0, P=25.0, D=10.0, limits=0.02)
    return setup, reduction.simulate(setup, make_strategy("qp"))


def test_seed_linearization_qp_agrees_with_clarabel(seed_setup):
    setup, run = seed_setup
    U = run.u[:-1]
    r = offline._Run.of(setup, U.shape[0], 0.0)
    qs, ys, s, ise = r.evaluate(U)
    u_scale = offline._torque_scale(U, r.lower, r.upper)
    C, Az, Bz = r.fmap.linearize(qs, ys, U, r.servo, r.t)
    qp = offline_qp.assemble(Az, Bz, C, s[1:], r.w, r.h, u_scale, ise)
    lo = (np.maximum(r.lower - U, -0.5 * u_scale) / u_scale).ravel()
    hi = (np.minimum(r.upper - U, 0.5 * u_scale) / u_scale).ravel()
    x, status = offline_qp.solve(qp, lo, hi, "riccati")
    ref, ref_status = offline_qp.solve(qp, lo, hi, "clarabel", tol=1e-10)
    assert status == "Solved" and ref_status == "Solved"
    v, v_ref = qp.v(x).ravel(), qp.v(ref).ravel()
    assert qp.model_change(x) == pytest.approx(qp.model_change(ref), rel=1e-8)
    assert qp.model_change(x) < -0.1  # a real step: the saturated start is far from the optimum
    assert qp.model_change(x) <= qp.model_change(ref) + 1e-12  # at least as good as the reference
    # the same active set, up to Clarabel stopping farther inside the box (measured: 1e-6 where Riccati's 1e-8)
    mine, theirs = active(v, lo, hi, 1e-6), active(v_ref, lo, hi, 1e-6)
    assert mine.sum() > 100 and np.all(mine <= active(v_ref, lo, hi, 1e-4)) and np.all(theirs <= mine)
    assert np.abs(qp.Aeq @ x).max() < 1e-10


def test_the_bound_is_the_same_with_either_backend(seed_setup):
    setup, run = seed_setup
    a = offline_optimum(setup, run.u[:-1], backend="riccati")
    b = offline_optimum(setup, run.u[:-1], backend="clarabel")
    assert a.status == b.status == "converged"
    assert a.ise < 0.5 * a.ise_start
    assert a.ise == pytest.approx(b.ise, rel=1e-8)
    assert np.all(np.abs(a.u) <= 0.02) and np.mean(np.abs(a.u) == 0.02) > 0.01


def test_a_rejected_step_reuses_the_linearization(seed_setup, monkeypatch):
    setup, run = seed_setup
    fmap_type = type(plant_map(setup.plant, 1, H))
    calls, evaluations = [], []
    real_linearize, real_evaluate = fmap_type.linearize, offline._Run.evaluate

    def counted(self, *args):
        calls.append(1)
        return real_linearize(self, *args)

    def first_trial_fails(self, U):
        evaluations.append(1)
        qs, ys, s, ise = real_evaluate(self, U)
        return (qs, ys, s, np.inf) if len(evaluations) == 2 else (qs, ys, s, ise)  # the start, then a rejection

    monkeypatch.setattr(fmap_type, "linearize", counted)
    monkeypatch.setattr(offline._Run, "evaluate", first_trial_fails)
    opt = offline_optimum(setup, run.u[:-1], max_iter=4)
    accepted = [e["accepted"] for e in opt.history]
    assert accepted[0] is False and all(accepted[1:])
    assert opt.history[1]["radius"] == 0.25 * opt.history[0]["radius"]
    # one linearization for the start and one after each accepted step but the last: none after the rejection
    assert len(calls) == 1 + sum(accepted[:-1])


def test_a_failed_riccati_qp_is_solved_by_the_reference(seed_setup, monkeypatch):
    from reduction.offline import riccati

    setup, run = seed_setup
    real = riccati.interior_point

    def failing(*args):
        V, Z, _, it = real(*args)
        return V, Z, riccati.NUMERICAL_ERROR, it

    monkeypatch.setattr(riccati, "interior_point", failing)
    opt = offline_optimum(setup, run.u[:-1], max_iter=2)
    assert opt.history[0]["qp_status"] == "riccati NumericalError; clarabel Solved"
    assert opt.ise < opt.ise_start
