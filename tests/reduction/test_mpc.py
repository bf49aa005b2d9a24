"""``mpc``: the block model and its condensed QP, the gate, bounds, and the claims on the seed arm.

Only :mod:`dynamics` and :mod:`reduction` are used (the seed case is built
here, not from the bundled study).  The full grid of the claims is the slow
test at the end and ``benchmarks/mpc_grid.py``.
"""

import numpy as np
import pytest

import dynamics
from reduction import Controller, RunSetup, ServoTask, simulate
from reduction.loop.preview import nominal_preview
from reduction.mpc import MPC, commanded_error_acceleration
from reduction.mpc_model import (
    BlockModel,
    box_qp,
    box_qp_active_set,
    condense,
    cost,
    hyperplane_segments,
    residual_qp,
    state_weights,
    unconstrained_torques,
)
from reduction.qp import make_backend
from reduction.registry import make_strategy

H, P_GAIN, D_GAIN = 0.002, 25.0, 10.0
Q0 = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]
PER_STEP = ("qp", "wls", "seed", "none")


def seed_arm(speed=3.0):
    model = dynamics.two_link_arm()
    path = dynamics.make_path("arctan", width=0.4, speed=speed, t_center=5.0, x_center=0.0, y=-0.6)
    return model, dynamics.PointTracking(model.n, model.point_names.index("end"), path)


def seed_run(limit=np.inf, speed=3.0, strategy=None, duration=10.0, engine="auto", **params):
    model, servo = seed_arm(speed)
    if isinstance(strategy, str):
        strategy = None if strategy == "none" else make_strategy(strategy, **params)
    return simulate(
        RunSetup(
            model,
            servo,
            Q0,
            h=H,
            duration=duration,
            P=P_GAIN,
            D=D_GAIN,
            limits=limit,
            priority=[0, 1],
            measurement="backward_difference",
        ),
        strategy=strategy,
        engine=engine,
    )


def tail(res, t_tail=2.0):
    """``(max ||s||, RMS ||s||, max |s1|, max |s2|)`` (m) after ``t_tail``."""
    s = res.servo_error[res.t > t_tail]
    norm = np.linalg.norm(s, axis=1)
    return norm.max(), np.sqrt(np.mean(norm**2)), np.abs(s[:, 0]).max(), np.abs(s[:, 1]).max()


def random_model(rng, K=7, l=2, delta=0.03):
    return BlockModel(
        delta=delta,
        A=rng.normal(size=(K, l, l)) * 5,
        u_ref=rng.normal(size=(K, l)) * 0.03,
        d0=rng.normal(size=l) * 0.1,
        e0=rng.normal(size=l) * 1e-3,
        edot0=rng.normal(size=l) * 1e-2,
    )


def direct_states(model, U):
    """States after each block by the double integrator's closed form, block by block."""
    U = np.reshape(U, (model.K, model.l))
    e, v = model.e0.copy(), model.edot0.copy()
    out = []
    for k in range(model.K):
        w = model.A[k] @ (U[k] - model.u_ref[k]) + model.d0
        e, v = e + v * model.delta + 0.5 * w * model.delta**2, v + w * model.delta
        out.append((e.copy(), v.copy()))
    return out


# -- the block model and its condensed QP -------------------------------------


def test_condensed_states_equal_direct_simulation(rng):
    model = random_model(rng)
    Gamma, b = condense(model)
    for _ in range(3):
        U = rng.normal(size=model.K * model.l) * 0.05
        X = (Gamma @ U + b).reshape(model.K, 2, model.l)
        for k, (e, v) in enumerate(direct_states(model, U)):
            np.testing.assert_allclose(X[k, 0], e, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(X[k, 1], v, rtol=1e-12, atol=1e-15)


def test_box_qp_is_the_horizon_cost(rng):
    model = random_model(rng)
    w, q_v, q_T, r = np.array([1.0, 2.0]), 0.01, 10.0, 1e-4
    P, q, lb, ub = box_qp(model, w, q_v, q_T, r, -np.ones(2) * 0.04, np.ones(2) * 0.04)
    assert np.allclose(P, P.T) and np.all(np.linalg.eigvalsh(P) > 0)
    assert lb.shape == ub.shape == (model.K * model.l,) and np.all(ub == 0.04)

    def direct(U):  # the cost from the direct simulation, by hand
        J = 0.0
        for k, (e, v) in enumerate(direct_states(model, U)):
            f = q_T if k == model.K - 1 else 1.0
            J += f * (np.sum(w * e * e) + q_v * np.sum(w * v * v))
        return J + r * np.sum((np.reshape(U, (model.K, -1)) - model.u_ref) ** 2)

    Gamma, b = condense(model)  # the same QP from the condensed states
    Qbar = state_weights(model.K, w, q_v, q_T)
    np.testing.assert_allclose(P, 2 * (Gamma.T @ (Qbar[:, None] * Gamma) + r * np.eye(q.size)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q, 2 * (Gamma.T @ (Qbar * b) - r * model.u_ref.reshape(-1)), rtol=1e-12, atol=1e-15)
    U1, U2 = rng.normal(size=(2, model.K * model.l)) * 0.05
    quad = lambda U: 0.5 * U @ P @ U + q @ U  # noqa: E731  (equal to the cost up to a constant)
    assert quad(U1) - quad(U2) == pytest.approx(direct(U1) - direct(U2), rel=1e-9)
    assert cost(model, U1, w, q_v, q_T, r) == pytest.approx(direct(U1), rel=1e-12)


def test_residual_qp_is_the_predicted_eq7_residual(rng):
    model = random_model(rng)
    w, r = np.array([1.0, 0.0]), 1e-4
    P, q = residual_qp(model, w, P_GAIN, D_GAIN, H, r)
    kappa = 1 + H * D_GAIN + H * H * P_GAIN

    def direct(U):
        Uk = np.reshape(U, (model.K, -1))
        states = [(model.e0, model.edot0)] + direct_states(model, U)[:-1]
        J = 0.0
        for k, (e, v) in enumerate(states):
            acc = model.A[k] @ (Uk[k] - model.u_ref[k]) + model.d0
            rho = acc + (D_GAIN * v + P_GAIN * (e + H * v)) / kappa
            J += np.sum(w * rho * rho)
        return J + r * np.sum((Uk - model.u_ref) ** 2)

    U1, U2 = rng.normal(size=(2, model.K * model.l)) * 0.05
    quad = lambda U: 0.5 * U @ P @ U + q @ U  # noqa: E731
    assert quad(U1) - quad(U2) == pytest.approx(direct(U1) - direct(U2), rel=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_warm_started_active_set_is_the_box_optimum(seed):
    rng = np.random.default_rng(seed)
    model = random_model(rng, K=12)
    P, q, lb, ub = box_qp(model, np.ones(2), 0.01, 10.0, 1e-4, -np.ones(2) * 0.02, np.ones(2) * 0.02)
    ref = make_backend("clarabel")(P, q, lb, ub)
    f = lambda x: 0.5 * x @ P @ x + q @ x  # noqa: E731
    for x0 in (np.zeros(q.size), rng.uniform(lb, ub), ref.x + rng.normal(size=q.size) * 1e-3):
        x = box_qp_active_set(P, q, lb, ub, x0)
        assert x is not None
        assert np.all(x >= lb) and np.all(x <= ub)
        g = P @ x + q  # KKT: zero gradient where free, pointing inwards at a bound
        free = (x > lb) & (x < ub)
        assert np.abs(g[free]).max(initial=0.0) <= 1e-10 * np.abs(q).max()
        assert np.all(g[x >= ub] <= 0) and np.all(g[x <= lb] >= 0)
        assert f(x) <= f(ref.x) + 1e-12 * abs(f(ref.x))  # no worse than the interior-point backend
        np.testing.assert_allclose(x, ref.x, atol=1e-5)


def test_segments_lie_on_the_line_inside_the_box(rng):
    K = 6
    a = rng.normal(size=(K, 2))
    u_ref = rng.normal(size=(K, 2)) * 0.01
    lo, up = -np.ones(2) * 0.04, np.ones(2) * 0.04
    inside = rng.uniform(lo, up, size=(K, 2))
    c = np.einsum("ka,ka->k", a, inside - u_ref)
    U0, N, tlo, thi = hyperplane_segments(a, c, u_ref, lo, up)
    assert np.all(tlo <= thi)
    for t in (tlo, thi, 0.5 * (tlo + thi)):
        U = (U0 + N @ t).reshape(K, 2)
        np.testing.assert_allclose(np.einsum("ka,ka->k", a, U - u_ref), c, atol=1e-12)
        assert np.all(U >= lo - 1e-12) and np.all(U <= up + 1e-12)


# -- the scaling of A, checked on the plant -------------------------------------


@pytest.fixture(scope="module")
def mid_run():
    """A case-A state at t = 4.5 s of the seed arm (speed 3), the CTC step and its B."""
    model, servo = seed_arm()
    res = simulate(RunSetup(model, servo, Q0, h=H, duration=4.5, P=P_GAIN, D=D_GAIN))
    k = res.t.size - 1
    q0, y0, t = res.q[k], res.y[k], res.t[k] + H
    ctc = dynamics.CTCStep(model, servo, P_GAIN, D_GAIN, H)
    full = ctc.solve(q0, y0, t)
    return model, servo, ctc, q0, y0, t, full, ctc.servo_sensitivity(q0, y0, t, full)


def test_servo_acceleration_moves_by_B_over_kappa(mid_run):
    """Perturb u on the plant for one step: the servo acceleration moves by ``B du / kappa`` (not ``/(h kappa)``)."""
    model, servo, ctc, q0, y0, t, full, B = mid_run
    kappa = 1 + H * D_GAIN + H * H * P_GAIN
    plant = dynamics.Plant(model, 4)
    _, ya = plant.step(q0, y0, full.u, H)
    for j in range(2):
        du = np.zeros(2)
        du[j] = 1e-3
        _, yb = plant.step(q0, y0, full.u + du, H)
        measured = servo.G @ (yb - ya) / H
        np.testing.assert_allclose(measured, B @ du / kappa, rtol=5e-3, atol=1e-7)


# -- a real active step -----------------------------------------------------------


@pytest.fixture(scope="module")
def active_step():
    """The task of the seed arm at t = 4.5 s, limit 0.04 N m (the gate open), with the mpc strategy."""
    model, servo = seed_arm()
    limit = 0.04
    setup = RunSetup(model, servo, Q0, h=H, duration=4.5, P=P_GAIN, D=D_GAIN, limits=limit)
    before = simulate(setup, make_strategy("qp"))
    k = before.t.size - 1
    q0, y0, t = before.q[k], (before.q[k] - before.q[k - 1]) / H, before.t[k] + H
    preview = nominal_preview(setup, n_steps=5000)
    servo.tabulate(np.arange(1, 5001) * H)
    tasks = []

    def make(**params):
        strategy = MPC(**params)
        reduce = strategy.reduce
        strategy.reduce = lambda task: (tasks.append(task), reduce(task))[1]
        lower, upper = dynamics.actuator_bounds(limit, 2)
        ctrl = Controller(
            dynamics.CTCStep(model, servo, P_GAIN, D_GAIN, H), lower, upper, strategy, None, (0, 1), preview
        )
        out = ctrl(q0, y0, t)
        return strategy, tasks[-1], out

    return model, servo, before, k, make


def test_block_model_predicts_the_plant(active_step):
    """The planned torques, applied open loop block by block, move the plant as the block model predicts."""
    model, servo, before, k, make = active_step
    strategy, task, out = make()
    bm = strategy.block_model(task)
    U = strategy._plan[1]["U"]
    m = int(round(bm.delta / H))
    plant = dynamics.Plant(model)
    q, y, t = before.q[k].copy(), before.y[k].copy(), before.t[k]
    predicted = direct_states(bm, U)
    for kb in range(10):  # 0.4 s
        for _ in range(m):
            q, y = plant.step(q, y, U[kb], H)
            t += H
        e = servo.errors(q[None], np.array([t]))[0]
        assert np.all(np.abs(e - predicted[kb][0]) <= 0.1 * np.abs(predicted[kb][0]) + 2e-4), kb


def test_block_zero_at_u_star_gives_the_commanded_acceleration(active_step):
    *_, make = active_step
    strategy, task, _ = make()
    bm = strategy.block_model(task)
    edd = bm.accelerations(np.tile(task.u_star, (bm.K, 1)))[0]
    np.testing.assert_allclose(edd, commanded_error_acceleration(task, task.e0, task.edot0), atol=1e-14)
    assert np.all(np.isfinite(unconstrained_torques(bm, P_GAIN, D_GAIN, task.u_star)))


def test_priority_keeps_level_one_and_reduce_reproduces_u0(active_step):
    *_, make = active_step
    strategy, task, out = make(mode="priority", output="reduce")
    plan = strategy._plan[1]
    bm = strategy.block_model(task)
    a = bm.A[:, 0, :]
    level1 = np.einsum("ka,ka->k", a, plan["U1"].reshape(bm.K, 2) - bm.u_ref)
    np.testing.assert_allclose(np.einsum("ka,ka->k", a, plan["U"] - bm.u_ref), level1, atol=1e-12)
    red = strategy.reduce(task)
    u0 = plan["U"][0]
    if red.held.all():
        np.testing.assert_array_equal(red.values, u0)
    else:  # the linearized reduced step S B (u - u*) = 0 with the held inputs fixed gives u0
        assert red.info["cond_SB"] < 1e8
        np.testing.assert_allclose(red.S @ task.B @ (u0 - task.u_star), 0.0, atol=1e-12)


def test_task_without_preview(active_step):
    """A task built by hand (no preview, no error state): the gate and the QP still answer."""
    *_, make = active_step
    _, task, _ = make()
    bare = ServoTask(
        B=task.B,
        u_star=task.u_star,
        u_trial=task.u_star,
        lower=task.lower * 0.5,
        upper=task.upper * 0.5,
        weights=np.ones(2),
        priority=(0, 1),
        u_prev=task.u_star,
        held=np.zeros(2, bool),
        held_values=task.u_star,
    )
    red = MPC()(bare)
    assert red.held.all() and np.all(np.abs(red.values) <= 0.02 + 1e-12)
    wide = ServoTask(**{**bare.__dict__, "lower": -np.ones(2), "upper": np.ones(2)})
    assert MPC()(wide).is_identity


# -- closed loop --------------------------------------------------------------


@pytest.mark.parametrize(
    "limit, params",
    [(np.inf, {}), (0.5, {}), (0.5, {"mode": "priority"}), (0.5, {"output": "reduce"})],
    ids=["no-limit", "weighted", "priority", "reduce"],
)
def test_gate_leaves_case_a_unchanged_bit_for_bit(limit, params):
    res = seed_run(limit, strategy="mpc", **params)
    ref = seed_run(strategy=None, engine=res.engine)  # the loop mpc ran (compiled where it has the kernel): to the bit
    np.testing.assert_array_equal(res.u_cmd, ref.u_cmd)
    np.testing.assert_array_equal(res.servo_error, ref.servo_error)
    assert res.strategy_info.get("active", {"sum": 0})["sum"] == 0


@pytest.mark.parametrize("params", [{}, {"output": "reduce"}, {"mode": "priority"}], ids=["hold", "reduce", "priority"])
def test_bounds_respected(params):
    """(Determinism: tests/reduction/test_conformance.py::test_deterministic runs every mpc variant twice.)"""
    limit = 0.03
    res = seed_run(limit, strategy="mpc", duration=6.5, **params)
    assert res.status == "ok", res.message
    assert np.nanmax(np.abs(res.u_cmd)) <= limit + 1e-9  # nothing left to the actuator to clip
    assert res.held.any() and res.strategy_info["active"]["sum"] > 0


def grid_point(limit, speed):
    """Tail metrics of the per-step strategies, mpc and mpc[mode=priority] at one grid point."""
    per = {name: tail(seed_run(limit, speed, name)) for name in PER_STEP}
    best = min(per, key=lambda n: per[n][0])
    return per, best, tail(seed_run(limit, speed, "mpc")), tail(seed_run(limit, speed, "mpc", mode="priority"))


@pytest.mark.parametrize(
    "limit, speed",
    [(0.04, 3.0), pytest.param(0.02, 5.0, marks=pytest.mark.slow)],  # the grid point: test_claims_over_the_grid
    ids=["seed-case", "0.02Nm-speed5"],
)
def test_mpc_beats_the_best_per_step_strategy(limit, speed):
    per, best, mpc, _ = grid_point(limit, speed)
    assert per[best][0] > 1e-3
    assert mpc[0] <= 0.8 * per[best][0] and mpc[1] <= 0.8 * per[best][1], (best, per[best], mpc)


#: Where row 1 can be kept, both the seed's rule and level 1 of the priority mode hold it on the CTC
#: law, and max |s1| is the CTC's own lag (0.19 mm; case A: 0.186 mm): equal to a few um.
S1_TIE = 5e-6


def test_priority_mode_dominates_the_seed_rule_on_the_seed_case():
    seed = tail(seed_run(0.04, 3.0, "seed"))
    prio = tail(seed_run(0.04, 3.0, "mpc", mode="priority"))
    assert prio[2] <= seed[2] + S1_TIE  # s1 kept as well as the seed's rule keeps it
    assert prio[3] <= 0.5 * seed[3]  # s2 far smaller


@pytest.mark.slow
def test_claims_over_the_grid():
    """Limits {0.02, 0.03, 0.04, 0.06} N m x speeds {1, 3, 5} 1/s (about 5 min; also benchmarks/mpc_grid.py)."""
    ratios = []
    for limit in (0.02, 0.03, 0.04, 0.06):
        for speed in (1.0, 3.0, 5.0):
            per, best, mpc, prio = grid_point(limit, speed)
            if per[best][0] <= 1e-3:
                continue
            rmax, rrms = mpc[0] / per[best][0], mpc[1] / per[best][1]
            assert rmax <= 0.8 and rrms <= 0.8, (limit, speed, best, rmax, rrms)
            ratios.append((rmax, rrms))
            assert prio[2] <= per["seed"][2] + S1_TIE, (limit, speed)
            assert prio[3] <= 0.9 * per["seed"][3], (limit, speed)
    assert len(ratios) == 8
    assert np.median(np.array(ratios), axis=0).max() <= 0.6


def test_an_inexact_backend_answer_is_clipped_and_counted_a_missing_one_fails():
    """Noisy measurements can leave the warm start far off; a finite backend answer that misses the
    optimality check is still a feasible plan once clipped, an answer without numbers is a failure."""
    from types import SimpleNamespace

    from dynamics.errors import QPError, StrategyError

    strategy = make_strategy("mpc")._solver
    strategy.inexact = 0
    lb, ub = -np.ones(3), np.ones(3)
    P, q = np.eye(3), np.zeros(3)

    def inexact(*args):
        raise QPError("almost solved", solution=SimpleNamespace(x=np.array([0.5, 2.0, -3.0])))

    strategy._backend = inexact
    np.testing.assert_array_equal(strategy.backend_solution(P, q, lb, ub), [0.5, 1.0, -1.0])
    assert strategy.inexact == 1

    def empty(*args):
        raise QPError("no point", solution=SimpleNamespace(x=np.full(3, np.nan)))

    strategy._backend = empty
    with pytest.raises(StrategyError, match="QP backend clarabel failed"):
        strategy.backend_solution(P, q, lb, ub)
