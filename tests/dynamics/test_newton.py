"""Newton-Raphson of the CTC step: quadratic convergence, iteration counts, failures as data."""

import numpy as np
import pytest

import dynamics
import reduction

#: Residuals at or below this are round-off: R6 rows carry 1/h^2 = 2.5e5 times coordinates of order
#: 0.3, so one unit in the last place of a row is 2.2e-16 * 2.5e5 * 0.3 = 1.7e-11 (plateaus seen:
#: 1.4e-11 here, lower elsewhere, depending on the order of BLAS sums).
ROUND_OFF = 5e-11
#: Bound of the quadratic-convergence constant (observed ~1e-5 on the seed arm).
C_QUADRATIC = 1e-3


@pytest.fixture(scope="module")
def mid_run_step(seed):
    """A measured state at t = 0.5 s of a short seed run, the step that follows and its solution."""
    result = reduction.simulate(
        reduction.RunSetup(seed.model, seed.servo, seed.q0, seed.y0, h=seed.h, duration=0.6, P=seed.P, D=seed.D)
    )
    assert result.status == "ok", result.message
    k = 250
    q0 = result.q[k]
    y0 = (result.q[k] - result.q[k - 1]) / seed.h  # what backward_difference would read
    ctc = seed.ctc_step()
    t = result.t[k + 1]
    solution = ctc.solve(q0, y0, t)
    assert solution.converged, solution.message
    return ctc, q0, y0, t, solution


def convergence_orders(history):
    """Observed orders ``log(r_{k+1}/r_k) / log(r_k/r_{k-1})`` above round-off."""
    r = np.array([x for x in history if x > ROUND_OFF])
    return np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])


@pytest.mark.parametrize("scale", [0.3, 1.0, 3.0])
def test_quadratic_convergence_from_a_perturbed_guess(mid_run_step, scale):
    ctc, q0, y0, t, solution = mid_run_step
    rng = np.random.default_rng(int(10 * scale))
    guess = (
        solution.y + scale * rng.normal(0.0, 1.0, 6),  # m/s, ~10^3 times the step's change
        solution.lam * (1.0 + scale),
        solution.u + scale * rng.normal(0.0, 0.1, 2),  # N m
    )
    step = ctc.solve(q0, y0, t, guess)
    assert step.converged, step.message
    r = np.array(step.history)
    assert r[0] > 1.0, "the guess should be far off"
    assert r[-1] <= ctc.tol
    for r_k, r_next in zip(r[:-1], r[1:]):
        if r_next > ROUND_OFF:
            assert r_next <= C_QUADRATIC * r_k**2, f"not quadratic: {r_k:.3g} -> {r_next:.3g} in {r}"
    orders = convergence_orders(r)
    assert orders.size >= 1, f"too few iterations above round-off to see an order: {r}"
    # asymptotically 2; far from the root (large scale) the first estimate is lower
    assert orders[-1] > 1.8 and np.all(orders > 1.5), f"observed orders {orders} in history {r}"
    # the same root as the warm-started solve
    np.testing.assert_allclose(step.u, solution.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(step.y, solution.y, rtol=0, atol=1e-10)


def test_history_runs_down_to_round_off_with_zero_tolerance(mid_run_step):
    """With ``tol = 0`` the iteration reaches round-off, then reports non-convergence as data."""
    ctc, q0, y0, t, solution = mid_run_step
    strict = dynamics.CTCStep(ctc.model, ctc.servo, ctc.P, ctc.D, ctc.h, tol=0.0, max_iter=8)
    step = strict.solve(q0, y0, t, (solution.y + 1.0, solution.lam, solution.u + 0.1))
    assert not step.converged and "did not converge" in step.message
    assert step.iterations == 8 and len(step.history) == 9
    assert min(step.history) < ROUND_OFF
    assert np.all(convergence_orders(step.history) > 1.8)


def test_warm_started_iteration_counts_in_the_seed_run(seed_run_a):
    iterations = seed_run_a.newton_iterations[:-1]  # the last sample has no step
    assert iterations.min() >= 1
    assert iterations.mean() < 3.0, np.bincount(iterations)
    assert iterations.max() <= 5, np.bincount(iterations)


def full_stretch(angle, L1=0.4, L2=0.4):
    """Natural coordinates of the arm stretched out along ``angle`` (rad)."""
    e = np.array([np.cos(angle), np.sin(angle)])
    return np.concatenate([[0.0, 0.0], L1 * e, (L1 + L2) * e])


#: Each unsolvable step and the reason its result must give.
BAD_STEPS = {
    "NaN position": "non-finite residual",
    "NaN velocity": "non-finite residual",
    "infinite velocity": "non-finite residual",
    "full stretch towards the target": "singular Newton Jacobian",
    "full stretch along x": "singular Newton Jacobian",
    "absurd gain P = 1e12": "did not converge in 25 iterations",
}


def bad_step(seed, label):
    """``(CTCStep, q0, y0, t)`` of a step that cannot be solved."""
    q0, _ = dynamics.project(seed.model, seed.q0, seed.y0)
    rest = np.zeros(6)
    nan_q = q0.copy()
    nan_q[3] = np.nan
    return {
        "NaN position": (seed.ctc_step(), nan_q, rest, seed.h),
        "NaN velocity": (seed.ctc_step(), q0, np.full(6, np.nan), seed.h),
        "infinite velocity": (seed.ctc_step(), q0, np.full(6, np.inf), seed.h),
        "full stretch towards the target": (seed.ctc_step(), full_stretch(-np.pi / 2), rest, seed.h),
        "full stretch along x": (seed.ctc_step(), full_stretch(0.0), rest, seed.h),
        "absurd gain P = 1e12": (dynamics.CTCStep(seed.model, seed.servo, 1e12, seed.D, seed.h), q0, rest, seed.h),
    }[label]


@pytest.mark.parametrize("label", BAD_STEPS)
def test_bad_step_returns_not_converged_without_raising(seed, label):
    ctc, q0, y0, t = bad_step(seed, label)
    with np.errstate(all="ignore"):
        step = ctc.solve(q0, y0, t)
    assert not step.converged
    assert BAD_STEPS[label] in step.message and f"t={t:.6g} s" in step.message, step.message
    # the counters describe what happened: one residual per iteration plus the last
    assert len(step.history) == step.iterations + 1
    assert step.residual == step.history[-1] or (np.isnan(step.residual) and np.isnan(step.history[-1]))
    if "did not converge" in BAD_STEPS[label]:
        assert step.iterations == ctc.max_iter and step.residual > ctc.tol
    else:  # detected at the first residual or the first Jacobian, before any update
        assert step.iterations == 0


def test_closed_loop_records_a_failed_step(seed):
    """A run whose first step is singular ends early with status newton_failed, not an exception."""
    result = reduction.simulate(
        reduction.RunSetup(
            seed.model,
            seed.servo,
            full_stretch(-np.pi / 2),
            h=seed.h,
            duration=0.1,
            P=seed.P,
            D=seed.D,
            check_path=False,
        )
    )
    assert result.status == "newton_failed"
    assert result.message
    assert result.t.size == 1


@pytest.mark.parametrize(
    "held, S",
    [
        (None, np.eye(2)),  # the documented identity, given explicitly
        (np.zeros(2, dtype=bool), np.eye(2)),  # "nothing held", as a strategy returns it
        (np.zeros(2, dtype=bool), np.array([[0.0, 2.0], [1.0, 0.0]])),  # any invertible S, l_c = l
    ],
    ids=["S=I", "held=none,S=I", "held=none,S=permuted"],
)
def test_full_rank_reduction_without_held_inputs_is_the_classical_step(mid_run_step, held, S):
    """With no input held, ``S R7 = 0`` for an invertible S (l_c = l) has the classical root.

    The Newton iteration has to run (cold start), so the reduced-row Jacobian is formed.
    """
    ctc, q0, y0, t, solution = mid_run_step
    try:
        step = ctc.solve(q0, y0, t, None, held, None if held is None else np.zeros(2), S)
    except Exception as exc:  # the step must return data, not raise, for documented arguments
        pytest.fail(
            f"CTCStep.solve(held={held}, S={S.tolist()}) raised {type(exc).__name__}: {exc} "
            "(with no input held, `free` is slice(None) and CTCStep._columns(slice(None)) "
            "builds an object array that cannot index the Jacobian's columns)"
        )
    assert step.converged, step.message
    np.testing.assert_allclose(step.u, solution.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(step.y, solution.y, rtol=0, atol=1e-10)
