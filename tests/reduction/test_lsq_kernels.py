"""The compiled least squares and box QP of the strategy kernels against NumPy and brute force."""

from itertools import product

import numpy as np
import pytest

from reduction.loop.compiled.lsq import box_qp, min_norm_lstsq, singular_values


@pytest.mark.parametrize("shape, rank", [((3, 2), 2), ((4, 3), 3), ((3, 3), 2), ((2, 2), 1), ((5, 1), 1)])
def test_least_squares_is_numpys_minimum_norm_solution(shape, rank):
    rng = np.random.default_rng(sum(shape) + rank)
    for _ in range(20):
        A = rng.normal(size=(shape[0], rank)) @ rng.normal(size=(rank, shape[1]))
        b = rng.normal(size=shape[0])
        rcond = np.finfo(float).eps * max(shape)
        np.testing.assert_allclose(min_norm_lstsq(A, b, rcond), np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-10)
        np.testing.assert_allclose(np.sort(singular_values(A))[::-1], np.linalg.svd(A)[1], atol=1e-12)


def brute_force(P, q, lb, ub):
    """The box QP's minimiser: the best feasible point over all 3^k choices of free / lower / upper."""
    k, best, best_f = q.size, None, np.inf
    for sides in product((0, -1, 1), repeat=k):
        x = np.where(np.array(sides) == -1, lb, np.where(np.array(sides) == 1, ub, 0.0))
        free = np.array(sides) == 0
        if free.any():
            rhs = -(q[free] + P[np.ix_(free, ~free)] @ x[~free])
            x[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
        if np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12):
            f = 0.5 * x @ P @ x + q @ x
            if f < best_f:
                best, best_f = x, f
    return best


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_box_qp_finds_the_minimiser(k):
    rng = np.random.default_rng(k)
    for trial in range(50):
        L = rng.normal(size=(k, k))
        P = L @ L.T + 1e-3 * np.eye(k)
        q = rng.normal(size=k) * 3
        lb, ub = -rng.uniform(0.1, 1, k), rng.uniform(0.1, 1, k)
        if trial % 5 == 0:
            lb[0] = ub[0] = 0.3  # a held input
        x = box_qp(P, q, lb, ub)
        np.testing.assert_allclose(x, brute_force(P, q, lb, ub), atol=1e-9)
        assert np.all(x >= lb) and np.all(x <= ub)
