"""The ``active-set`` QP backend: the NumPy reference of the compiled ``qp`` kernel's box QP.

Against the kernel (:func:`reduction.loop.compiled.lsq.box_qp`) on the same problems, against
enumeration of every active set, and against the library backends; its failures.
"""

import itertools

import numpy as np
import pytest
from test_qp_backends import random_box_qp

from reduction.errors import QPError
from reduction.loop.compiled.lsq import box_qp
from reduction.qp import make_backend

CASES = [(seed, k, p, x) for seed in range(6) for k in (1, 2, 3, 4) for p in (1.0, 1e4) for x in (1e-2, 1.0)]


def enumerated_optimum(P, q, lb, ub):
    """``argmin 1/2 x^T P x + q^T x`` over the box: every lower/free/upper pattern, the best feasible KKT point."""
    k, best, arg = q.size, np.inf, None
    for sides in itertools.product((-1, 0, 1), repeat=k):
        sides = np.array(sides)
        bound = np.where(sides > 0, ub, lb)
        if not np.all(np.isfinite(bound[sides != 0])):
            continue
        x, F = bound.copy(), sides == 0
        if F.any():
            x[F] = np.linalg.solve(P[np.ix_(F, F)], -q[F] - P[np.ix_(F, ~F)] @ x[~F])
        if np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12):
            f = 0.5 * x @ P @ x + q @ x
            if arg is None or f < best - 1e-15 * max(1.0, abs(best)):
                best, arg = f, x
    return arg


@pytest.mark.parametrize("seed, k, p_scale, x_scale", CASES)
def test_the_reference_is_the_kernel_and_the_enumerated_optimum(seed, k, p_scale, x_scale):
    P, q, lb, ub = random_box_qp(seed, k, p_scale, x_scale)
    x = make_backend("active-set")(P, q, lb, ub).x
    scale = max(1.0, np.abs(x).max())
    np.testing.assert_allclose(box_qp(P, q, lb, ub), x, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(enumerated_optimum(P, q, lb, ub), x, rtol=0, atol=1e-9 * scale)


def test_the_reference_agrees_with_the_library_backends():
    for seed, k, p_scale, x_scale in CASES[::5]:
        P, q, lb, ub = random_box_qp(seed, k, p_scale, x_scale)
        x = make_backend("active-set")(P, q, lb, ub).x
        for name in ("daqp", "osqp"):
            np.testing.assert_allclose(make_backend(name)(P, q, lb, ub).x, x, atol=1e-6 * max(1.0, np.abs(x).max()))


def test_a_semidefinite_p_is_declined_with_the_reason():
    P = np.array([[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(QPError, match="active-set: status P is not positive definite"):
        make_backend("active-set")(P, np.array([1.0, -1.0]), -np.ones(2), np.ones(2))


def test_no_variable_is_solved():
    sol = make_backend("active-set")(np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0))
    assert sol.found and sol.x.shape == (0,)
