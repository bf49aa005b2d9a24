"""The compiled kernels take quadratic input columns ``H[i, j] = e[j, i] + (E_j q)_i + q^T W_ji q``.

On the two-link arm with a random symmetric ``W`` (:mod:`quadratic`), and
again with a random constant part ``e`` beside it, each
kernel against the generic model-interface code it fuses (the reference)
and against central differences: the dense kernels of the Python loop
(:mod:`dynamics.compiled.kernels`), the in-place ones of the compiled loop
(:mod:`dynamics.compiled.inplace`) and the plant step's forward-mode
derivative of the offline bound (:mod:`reduction.offline.derivative`).
"""

import numpy as np
import pytest
from numba import typeof
from quadratic import generic, with_quadratic_inputs

from dynamics import CTCStep, Friction, Plant, make_path, project
from dynamics.compiled import inplace, model_data
from dynamics.model import ConstrainedModel, fused
from dynamics.systems import assemble, get_system
from dynamics.tolerances import PROJECTION_ITER
from reduction.offline.kernels import plant_map

CASES = 8
FRICTIONS = {"none": None, "friction": Friction(viscous=0.05, coulomb=0.2, smoothing=0.5, compensated=True)}
H_STEP = 0.002


@pytest.fixture(scope="module", params=["W", "W+e"])
def arm(request):
    """The arm with ``W`` (and ``e``), its point-tracking servo and a consistent configuration on the path."""
    entry = get_system("two_link")
    model = with_quadratic_inputs(entry.build(), seed=3, constant=0.5 if request.param == "W+e" else 0.0)
    servo = entry.servo(model, make_path("arctan", speed=3.0))
    return model, servo, assemble(model, servo, entry.guess, np.zeros(model.l))


def states(rng, model, q0, spread=0.05):
    for _ in range(CASES):
        yield project(model, q0 + rng.normal(0, spread, model.n), rng.normal(0, 0.5, model.n))


def work(model):
    n, m, l = model.n, model.m, model.l
    return (np.empty((m, n)), np.empty((n, l)), np.empty((n, m)), np.empty((m, m)), np.empty(n), np.empty(m),
            np.empty(m, dtype=np.int64))  # fmt: skip


def test_the_quadratic_part_is_not_negligible(arm, rng):
    model, _, q0 = arm
    e = np.zeros((model.l, model.n)) if model.e is None else model.e
    for q, _ in states(rng, model, q0):
        linear = np.einsum("jik,k->ij", model.E, q)
        quadratic = np.einsum("jiab,a,b->ij", model.W, q, q)
        np.testing.assert_allclose(model.input_matrix(q), e.T + linear + quadratic, rtol=1e-13, atol=1e-13)
        assert 0.05 < np.abs(quadratic).max() / np.abs(linear).max() < 1.0
        assert model.e is None or 0.05 < np.abs(e).max() / np.abs(linear).max() < 1.0


def test_the_model_is_fused_and_its_data_type_is_a_planar_models(arm):
    """One compilation serves both: W's and e's entries have the same numba types with k = 0 entries or more."""
    model, _, _ = arm
    planar = get_system("two_link").build()
    assert fused(model)
    assert typeof(model.kernel_data()) == typeof(planar.kernel_data())
    assert typeof(model_data(model)) == typeof(model_data(planar))
    at, v = model.kernel_data()[6:]
    assert at.shape == (v.size, 4) and v.size > 0 and planar.kernel_data()[7].size == 0
    W, e, constant = np.zeros_like(model.W), np.zeros((model.l, model.n)), at[:, 2] < 0
    np.add.at(W, tuple(at[~constant].T), v[~constant])
    np.add.at(e, tuple(at[constant, :2].T), v[constant])
    np.testing.assert_array_equal(W, model.W)
    np.testing.assert_array_equal(e, 0.0 if model.e is None else model.e)
    assert np.all(at[constant, 3] < 0) and np.all(at[~constant] >= 0) and constant.any() == (model.e is not None)


@pytest.mark.parametrize("friction", FRICTIONS)
def test_accelerations_equal_the_generic_solve(arm, rng, friction):
    model, _, q0 = arm
    fr = FRICTIONS[friction]
    data, w, qdd = model_data(model, fr), work(model), np.empty(model.n)
    for q, y in states(rng, model, q0):
        u = rng.normal(0, 0.1, model.l)
        u_f = u if fr is None else u - fr.torques(model.input_matrix(q).T @ y)
        ref, lam_ref = ConstrainedModel.accelerations(model, q, y, u_f)
        dense, lam = model.accelerations(q, y, u_f)
        assert inplace.accelerations(q, y, u, data, qdd, w)
        scale = 1 + np.abs(ref).max()
        np.testing.assert_allclose(dense, ref, rtol=1e-11, atol=1e-11 * scale)
        np.testing.assert_allclose(lam, lam_ref, rtol=1e-11, atol=1e-11 * (1 + np.abs(lam_ref).max()))
        np.testing.assert_allclose(qdd, ref, rtol=1e-10, atol=1e-10 * scale)


def _central_jacobian(f, x, eps=1e-6):
    return np.column_stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(x.size)])


@pytest.mark.parametrize("friction", FRICTIONS)
def test_ctc_residual_and_jacobian_equal_the_python_reference_and_differences(arm, rng, friction):
    model, servo, q_ref = arm
    n, m, l = model.n, model.m, model.l
    fr = FRICTIONS[friction]
    ctc = CTCStep(model, servo, P=25.0, D=10.0, h=H_STEP, friction=fr)
    assert ctc._residual == ctc._fused_residual  # the Python loop steps a W model by the dense kernel
    data, tf = model_data(model, fr), np.zeros((2, l))
    R, q, dy = np.empty(n + m + l), np.empty(n), np.empty(n)
    Phi, H, J = np.empty((m, n)), np.empty((n, l)), np.empty((n + m + l, n + m + l))
    for q0, y0 in states(rng, model, q_ref):
        y, lam, u = y0 + rng.normal(0, 0.1, n), rng.normal(0, 1, m), rng.normal(0, 0.1, l)
        t = rng.uniform(0, 5)
        G, r, c_s, bias = servo.linear_terms(t)
        R_ref, J_ref = ctc.residual_jacobian(q0, y0, t, y, lam, u)  # the unfused reference
        R_fused, J_fused = ctc._fused_residual(q0, y0, t, y, lam, u)
        inplace.ctc_residual(q0, y0, y, lam, u, ctc.h, ctc.P, ctc.D, data, G, r, c_s, bias, R, q, dy, Phi, H, tf)
        inplace.ctc_jacobian(u, lam, y, ctc.h, ctc.P, ctc.D, data, G, q, Phi, H, tf, J)
        for R_k, J_k in ((R_fused, J_fused), (R, J)):
            np.testing.assert_allclose(R_k, R_ref, rtol=1e-11, atol=1e-9)
            np.testing.assert_allclose(J_k, J_ref, rtol=1e-11, atol=1e-9)

        def residual(x):
            return ctc.residual_jacobian(q0, y0, t, x[:n], x[n : n + m], x[n + m :], jacobian=False)[0]

        fd = _central_jacobian(residual, np.concatenate([y, lam, u]))
        np.testing.assert_allclose(J_ref, fd, rtol=1e-6, atol=1e-5 * np.abs(J_ref).max())


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("friction", FRICTIONS)
def test_plant_step_equals_the_python_steps(arm, rng, substeps, friction):
    model, _, q0 = arm
    fr = FRICTIONS[friction]
    dense = Plant(model, substeps, friction=fr)
    ref = Plant(generic(model), substeps, compiled=False, friction=fr)
    data, w, rk = model_data(model, fr), work(model), np.empty((9, model.n))
    assert dense._compiled
    for q, y in states(rng, model, q0):
        u = rng.normal(0, 0.05, model.l)
        q_r, y_r = ref.step(q, y, u, H_STEP)
        q_d, y_d = dense.step(q, y, u, H_STEP)
        q_k, y_k = q.copy(), y.copy()
        assert inplace.plant_step(q_k, y_k, u, H_STEP, substeps, data, PROJECTION_ITER, rk, w)
        for a, b in ((q_d, q_r), (q_k, q_r)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
        for a, b in ((y_d, y_r), (y_k, y_r)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)
        assert np.abs(q_k - q).max() > 0


def test_the_bounds_step_derivative_matches_finite_differences(arm):
    """The forward-mode derivative of the plant step (the offline bound's linearization) with ``W``."""
    model, servo, q0 = arm
    x0 = project(model, q0, np.zeros(model.n))
    k = np.arange(100)[:, None]
    U = 0.04 * np.sin(0.05 * k + np.array([0.0, 1.0]))
    t = np.arange(101) * H_STEP
    exact, fd = plant_map(model, 1, H_STEP), plant_map(model, 1, H_STEP, analytic=False)
    assert type(exact).__name__ == "CompiledMap"
    qs, ys = exact.rollout(*x0, U)
    qf, yf = fd.rollout(*x0, U)  # the Python plant's rollout
    np.testing.assert_allclose(qs, qf, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ys, yf, rtol=0, atol=1e-10)
    assert np.abs(qs[-1] - qs[0]).max() > 1e-3  # it moved
    Ca, Aa, Ba = exact.linearize(qs, ys, U, servo, t)
    Cf, Af, Bf = fd.linearize(qs, ys, U, servo, t)
    assert np.abs(Aa - Af).max() < 1e-7 * np.abs(Aa).max()
    assert np.abs(Ba - Bf).max() < 1e-6 * np.abs(Ba).max()
    np.testing.assert_allclose(Ca, Cf, atol=1e-12)
    planar = get_system("two_link").build()  # and W moves the derivative: the test sees it
    _, _, Bp = plant_map(planar, 1, H_STEP).linearize(qs, ys, U, servo, t)
    assert np.abs(Bp - Ba).max() > 1e-3 * np.abs(Ba).max()
