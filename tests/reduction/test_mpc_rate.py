"""``mpc`` with a known torque-rate limit: the constraints over the horizon, the QP with rows, the closed loop."""

import numpy as np
import pytest
from bundled import run_setup
from scipy.optimize import minimize

from dynamics.actuator import Actuator
from dynamics.errors import ParameterError, QPError
from reduction import simulate
from reduction.mpc_rate import Rows, gate_keeps, horizon, rate_rows, segment_rows
from reduction.qp.general import GENERAL_BACKENDS, solve_general_qp
from reduction.registry import get_strategy, make_strategy

RATE = 0.5  # N m/s: binds on the seed's case C after t = 4 s


def test_rate_rows_are_the_differences_of_consecutive_blocks():
    K, l, delta = 4, 3, 0.04
    rate = np.array([0.5, np.inf, 2.0])
    C, limit = rate_rows(K, l, rate, delta)
    U = np.random.default_rng(0).normal(size=(K, l))
    expected = [(U[k, j] - U[k - 1, j], rate[j] * delta) for k in range(1, K) for j in (0, 2)]  # no row for inf
    np.testing.assert_allclose(C @ U.reshape(-1), [d for d, _ in expected], rtol=0, atol=1e-15)
    np.testing.assert_allclose(limit, [r for _, r in expected], rtol=0, atol=0)


def test_horizon_boxes_block_zero_reachable_later_blocks_the_magnitude_box():
    step = (np.array([-0.01, -0.04]), np.array([0.03, 0.02]))
    magnitude = (np.full(2, -0.04), np.full(2, 0.04))
    hz = horizon(3, 2, *step, magnitude, np.array([0.5, 0.5]), 0.04)
    np.testing.assert_array_equal(hz.lb.reshape(3, 2), [step[0], magnitude[0], magnitude[0]])
    np.testing.assert_array_equal(hz.ub.reshape(3, 2), [step[1], magnitude[1], magnitude[1]])
    np.testing.assert_allclose(hz.rows.hi, 0.02)
    plain = horizon(3, 2, *step)  # no rate: the step's box on every block, no rows (today's mpc)
    assert plain.rows is None
    np.testing.assert_array_equal(plain.lb, np.tile(step[0], 3))


def test_the_gate_tests_block_zero_exactly_and_the_rest_with_the_margin_and_the_rates():
    mag = (np.full(2, -0.04), np.full(2, 0.04))
    hz = horizon(3, 2, *mag, mag, np.array([0.5, 0.5]), 0.04)  # rows: |du| <= 0.02 N m between blocks
    U = np.array([[0.0, 0.0], [0.019, 0.0], [0.038, 0.0]])
    assert gate_keeps(U, hz)
    assert not gate_keeps(U + [[0.0, 0.0], [0.0, 0.0], [0.003, 0.0]], hz)  # a rate row
    assert gate_keeps(U + [[0.0, 0.0], [0.0, 0.0], [0.003, 0.0]], hz, margin=0.005)
    assert not gate_keeps(U + [[0.0, 0.0], [0.0, 0.0], [0.003, 0.0]], hz, margin=-0.001)
    assert not gate_keeps(U + [[0.041, 0.0], [0.041, 0.0], [0.041, 0.0]], hz, margin=1.0)  # u* out: always
    assert not gate_keeps(np.full((3, 2), np.nan), hz, margin=1.0)
    near = np.array([[0.0395, 0.0], [0.03, 0.0], [0.03, 0.0]])  # u* 0.5 mN m inside the box, the rest 10
    assert gate_keeps(near, hz, margin=0.005) and not gate_keeps(near, hz, margin=-0.001)  # release: u* too
    assert gate_keeps(near - [[0.0095, 0.0], [0.0, 0.0], [0.0, 0.0]], hz, margin=-0.001)  # u* 10 mN m inside
    no_rate = horizon(3, 2, *mag)
    far = np.array([[0.0, 0.0], [0.0, 0.0], [0.039, 0.039]])
    assert gate_keeps(far, no_rate) and not gate_keeps(far, no_rate, margin=-0.002)


def _random_qp(seed, k=8, m=5):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(k, k))
    P, q = G @ G.T + 0.1 * np.eye(k), rng.normal(size=k)
    lb, ub = -0.5 * np.ones(k), 0.5 * np.ones(k)
    C = rng.normal(size=(m, k))
    return P, q, lb, ub, C, -0.2 * np.ones(m), 0.2 * np.ones(m)


@pytest.mark.parametrize("name", GENERAL_BACKENDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_qp_with_rows_against_scipy(name, seed):
    P, q, lb, ub, C, lo, hi = _random_qp(seed)
    x = solve_general_qp(name, P, q, lb, ub, C, lo, hi)
    ref = minimize(
        lambda x: 0.5 * x @ P @ x + q @ x,
        np.zeros(q.size),
        jac=lambda x: P @ x + q,
        bounds=list(zip(lb, ub)),
        constraints=[
            {"type": "ineq", "fun": lambda x: hi - C @ x, "jac": lambda x: -C},
            {"type": "ineq", "fun": lambda x: C @ x - lo, "jac": lambda x: C},
        ],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert ref.success
    assert np.abs(C @ ref.x).max() > 0.2 - 1e-9  # a row binds: the rows matter
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-6)


def test_qp_with_infeasible_rows_raises():
    P, q, lb, ub, C, lo, hi = _random_qp(0)
    with pytest.raises(QPError):
        solve_general_qp("daqp", P, q, lb, ub, np.vstack([C[:1], -C[:1]]), np.array([0.1, 0.1]), np.array([1, 1.0]))


def test_segment_rows_are_the_rows_in_the_segment_coordinates():
    rng = np.random.default_rng(3)
    mag = (np.full(2, -1.0), np.full(2, 1.0))
    hz = horizon(4, 2, *mag, mag, np.array([0.5, 2.0]), 0.1)
    U0, N, t = rng.normal(size=8), rng.normal(size=(8, 4)), rng.normal(size=4)
    rows = segment_rows(hz, U0, N, slack=0.0)
    Ct = rows.C @ t
    np.testing.assert_allclose(Ct - rows.hi, hz.rows.C @ (U0 + N @ t) - hz.rows.hi, atol=1e-14)
    assert isinstance(rows, Rows) and segment_rows(horizon(4, 2, *mag), U0, N) is None


@pytest.mark.parametrize(
    "key, value", [("gate_margin", -1e-3), ("gate_margin", np.nan), ("gate_release", np.inf), ("gate_release", -1.0)]
)
def test_gate_parameters_are_checked(key, value):
    with pytest.raises(ParameterError, match=key):
        make_strategy("mpc", **{key: value})


def test_rate_backend_is_checked():
    with pytest.raises(ParameterError, match="rate_backend"):
        make_strategy("mpc", rate_backend="active-set")


# -- the closed loop on the seed's case C ------------------------------------------------------------------------


def _tail(res, after=5.0):
    return np.linalg.norm(res.servo_error[res.t > after], axis=1).max()


@pytest.fixture(scope="module")
def case_c_runs():
    """mpc on case C for 6 s at 0.5 N m/s, the controller knowing the rate and blind to it (about 35 s)."""
    setup = run_setup("seed_cases", "C").replace(duration=6.0)
    runs = {}
    for known in (True, False):
        runs[known] = simulate(setup.replace(actuator=Actuator(rate_limit=RATE, known=known)), get_strategy("mpc")())
    return setup, runs


def test_mpc_that_knows_the_rate_beats_itself_blind(case_c_runs):
    """Measured (t > 5 s): 6.76 mm known against 30.3 mm blind (10 s runs: 6.76 / 30.1; qp: 25.4 / 25.3)."""
    _, runs = case_c_runs
    known, blind = _tail(runs[True]), _tail(runs[False])
    assert known < 0.5 * blind
    assert runs[True].strategy_info["rate_solves"]["sum"] > 0  # the rows bound in the QP


def test_no_mpc_run_exceeds_the_rate(case_c_runs):
    setup, runs = case_c_runs
    for res in runs.values():
        assert res.status == "ok"
        du = np.abs(np.diff(res.u[:-1], axis=0))
        assert np.all(du <= RATE * setup.h * (1 + 1e-12))
        assert du.max() >= RATE * setup.h * (1 - 1e-9)  # it binds
    dc = np.abs(np.diff(np.clip(runs[True].u_cmd[:-1], setup.lower, setup.upper), axis=0))
    assert np.all(dc <= RATE * setup.h * (1 + 1e-9))  # mpc's own commands stay in the reachable box


def test_gate_release_applies_right_after_a_planned_step_only():
    from types import SimpleNamespace

    strategy = make_strategy("mpc", gate_margin=0.003, gate_release=0.002)
    task = SimpleNamespace(step=6)
    assert strategy._gate_margin(task) == 0.003
    strategy._plan = (5, {})
    assert strategy._gate_margin(task) == -0.002
    strategy._plan = (4, {})
    assert strategy._gate_margin(task) == 0.003


@pytest.mark.parametrize("backend", [b for b in GENERAL_BACKENDS if b != make_strategy("mpc").params["rate_backend"]])
def test_every_rate_backend_keeps_the_box_and_the_rate(backend):
    """The conformance suite's ``rate_backend`` variants, run where their QPs are solved: the rows bind from
    t = 4.4 s (about 190 QPs with rows by 4.6 s; OSQP to its 1e-9 tolerance takes ~0.1 s each)."""
    setup = run_setup("seed_cases", "C").replace(duration=4.6, actuator=Actuator(rate_limit=RATE, known=True))
    res = simulate(setup, make_strategy("mpc", rate_backend=backend))
    assert res.status == "ok", res.message
    assert res.strategy_info["rate_solves"]["sum"] > 0
    assert np.nanmax(np.abs(res.u_cmd[:-1]) - setup.upper) <= 1e-9
    assert np.all(np.abs(np.diff(res.u[:-1], axis=0)) <= RATE * setup.h * (1 + 1e-12))
