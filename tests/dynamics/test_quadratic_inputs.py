"""The quadratic input columns ``H(q)[i, j] = (E_j q)_i + q^T W_ji q`` of a natural-coordinate model.

A spatial torque between two moving bodies about a joint axis makes a column
of ``H`` quadratic in ``q`` (:mod:`dynamics.model`); these checks hold the
model interface to its definition and to finite differences, on the two-link
arm with a random symmetric ``W`` added.
"""

from dataclasses import replace

import numpy as np
import pytest

from dynamics import two_link_arm
from dynamics.errors import ParameterError
from dynamics.model import ConstrainedModel, fused


def _with_quadratic_inputs(seed=0):
    model = two_link_arm()
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(model.l, model.n, model.n, model.n))
    return replace(model, W=0.5 * (W + W.swapaxes(2, 3))), rng


def test_input_matrix_is_the_definition():
    model, rng = _with_quadratic_inputs()
    q = rng.normal(size=model.n)
    expected = np.einsum("jik,k->ij", model.E, q) + np.einsum("jiab,a,b->ij", model.W, q, q)
    np.testing.assert_allclose(model.input_matrix(q), expected, rtol=1e-13, atol=1e-13)


def test_input_matrix_jacobian_against_central_differences():
    model, rng = _with_quadratic_inputs(1)
    q, u = rng.normal(size=model.n), rng.normal(size=model.l)
    eps = 1e-6
    fd = np.column_stack(
        [
            (model.input_matrix(q + eps * e) @ u - model.input_matrix(q - eps * e) @ u) / (2 * eps)
            for e in np.eye(model.n)
        ]
    )
    np.testing.assert_allclose(model.input_matrix_jacobian(q, u), fd, rtol=1e-8, atol=1e-8)


def test_a_model_with_quadratic_inputs_is_fused_and_its_compiled_accelerations_solve_the_dae():
    model, rng = _with_quadratic_inputs(2)
    assert fused(two_link_arm()) and fused(model)
    q, y, u = np.array([0, 0, 0.3, -0.2, 0.5, -0.5]), rng.normal(size=model.n), rng.normal(size=model.l)
    qdd, lam = model.accelerations(q, y, u)
    M, Phi_q = model.mass, model.constraint_jacobian(q)
    np.testing.assert_allclose(M @ qdd + Phi_q.T @ lam, model.forces(q, y) + model.input_matrix(q) @ u, atol=1e-10)
    np.testing.assert_allclose(Phi_q @ qdd, -model.constraint_velocity_term(q, y), atol=1e-10)
    np.testing.assert_allclose(qdd, ConstrainedModel.accelerations(model, q, y, u)[0], rtol=1e-12, atol=1e-12)


def test_a_W_of_the_wrong_shape_is_refused():
    model = two_link_arm()
    with pytest.raises(ParameterError, match="W has shape"):
        replace(model, W=np.zeros((model.l, model.n, model.n)))


def test_a_W_not_symmetric_in_its_last_two_axes_is_refused():
    model = two_link_arm()
    W = np.zeros((model.l, model.n, model.n, model.n))
    W[0, 1, 2, 3] = 1.0
    with pytest.raises(ParameterError, match="symmetric"):
        replace(model, W=W)


def test_a_constant_part_adds_to_h_and_leaves_the_jacobian():
    model, rng = _with_quadratic_inputs(3)
    e = rng.normal(size=(model.l, model.n))
    with_e = replace(model, e=e)
    q, u = rng.normal(size=model.n), rng.normal(size=model.l)
    np.testing.assert_allclose(with_e.input_matrix(q), model.input_matrix(q) + e.T, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(with_e.input_matrix_jacobian(q, u), model.input_matrix_jacobian(q, u))
    assert fused(with_e)


def test_an_e_of_the_wrong_shape_is_refused():
    model = two_link_arm()
    with pytest.raises(ParameterError, match="e has shape"):
        replace(model, e=np.zeros((model.n, model.l)))
