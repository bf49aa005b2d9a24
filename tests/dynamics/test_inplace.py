"""The in-place kernels of the compiled loop (:mod:`dynamics.compiled.inplace`) equal the generic code.

Each kernel, on random consistent states of several systems, against the model-interface code
of :mod:`dynamics` it fuses: the CTC residual and Jacobian against
:meth:`dynamics.ctc.CTCStep.residual_jacobian`, the accelerations against
:meth:`dynamics.model.ConstrainedModel.accelerations`, the projection against
:func:`dynamics.plant.project`, the plant step against the Python steps of :class:`dynamics.Plant`; each
without and with joint friction (:mod:`dynamics.friction`).
"""

import numpy as np
import pytest

from dynamics import CTCStep, Friction, Plant, make_path, project
from dynamics.compiled import inplace
from dynamics.model import ConstrainedModel
from dynamics.systems import assemble, get_system
from dynamics.tolerances import PROJECTION_ITER

#: Systems with their task path: open chains with two and three inputs, a closed chain, an underactuated arm.
SYSTEMS = {
    "two_link": {"kind": "arctan", "speed": 3.0},
    "three_link": {"kind": "arctan", "speed": 1.0},
    "five_bar": {"kind": "arctan", "width": 0.2, "speed": 3.0, "t_center": 5.0, "x_center": 0.0, "y": 0.4},
    "passive_elbow": {"kind": "arctan", "speed": 1.0},
}
CASES = 10
#: No friction, and friction whose smooth Coulomb part is in its curved range at the test states' joint rates.
FRICTIONS = {"none": None, "friction": Friction(viscous=0.05, coulomb=0.2, smoothing=0.5, compensated=True)}


def system(name, gravity=None):
    entry = get_system(name)
    model = entry.build(**({} if gravity is None else {"gravity": gravity}))
    servo = entry.servo(model, make_path(**dict(SYSTEMS[name])))
    return model, servo, assemble(model, servo, entry.guess, np.zeros(servo.G.shape[0]))


def states(rng, model, q0, spread=0.02):
    """Random consistent states near ``q0``: a perturbed configuration and velocity, projected."""
    for _ in range(CASES):
        yield project(model, q0 + rng.normal(0, spread, model.n), rng.normal(0, 0.5, model.n))


def plant_work(model):
    n, m, l = model.n, model.m, model.l
    return (np.empty((m, n)), np.empty((n, l)), np.empty((n, m)), np.empty((m, m)), np.empty(n), np.empty(m),
            np.empty(m, dtype=np.int64))  # fmt: skip


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("friction", FRICTIONS)
def test_ctc_residual_and_jacobian_equal_the_generic_ones(rng, name, friction):
    model, servo, q_ref = system(name)
    n, m, l = model.n, model.m, model.l
    ctc = CTCStep(model, servo, P=25.0, D=10.0, h=0.002, friction=FRICTIONS[friction])
    data, tf = inplace.model_data(model, FRICTIONS[friction]), np.zeros((2, l))
    R, q, dy = np.empty(n + m + l), np.empty(n), np.empty(n)
    Phi, H, J = np.empty((m, n)), np.empty((n, l)), np.empty((n + m + l, n + m + l))
    for q0, y0 in states(rng, model, q_ref):
        y, lam, u = y0 + rng.normal(0, 0.1, n), rng.normal(0, 1, m), rng.normal(0, 0.1, l)
        t = rng.uniform(0, 5)
        G, r, c_s, bias = servo.linear_terms(t)
        inplace.ctc_residual(q0, y0, y, lam, u, ctc.h, ctc.P, ctc.D, data, G, r, c_s, bias, R, q, dy, Phi, H, tf)
        inplace.ctc_jacobian(u, lam, y, ctc.h, ctc.P, ctc.D, data, G, q, Phi, H, tf, J)
        R_ref, J_ref = ctc.residual_jacobian(q0, y0, t, y, lam, u)
        R_fused, J_fused = ctc._fused_residual(q0, y0, t, y, lam, u)  # the dense kernel of the Python loop
        np.testing.assert_allclose(R_fused, R_ref, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(J_fused, J_ref, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(R, R_ref, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(J, J_ref, rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(q, q0 + ctc.h * y, rtol=0, atol=1e-15)
        np.testing.assert_allclose(Phi, model.constraint_jacobian(q), rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("gravity", [0.0, 9.81])
@pytest.mark.parametrize("friction", FRICTIONS)
def test_accelerations_equal_the_generic_ones(rng, name, gravity, friction):
    model, _, q_ref = system(name, gravity)
    fr = FRICTIONS[friction]
    data, w, qdd = inplace.model_data(model, fr), plant_work(model), np.empty(model.n)
    for q, y in states(rng, model, q_ref):
        u = rng.normal(0, 0.1, model.l)
        assert inplace.accelerations(q, y, u, data, qdd, w)
        u_f = u if fr is None else u - fr.torques(model.input_matrix(q).T @ y)
        ref, _ = ConstrainedModel.accelerations(model, q, y, u_f)
        np.testing.assert_allclose(qdd, ref, rtol=1e-10, atol=1e-10 * (1 + np.abs(ref).max()))


@pytest.mark.parametrize("name", SYSTEMS)
def test_projection_equals_the_generic_one(rng, name):
    model, _, q_ref = system(name)
    data, w = inplace.model_data(model), plant_work(model)
    for _ in range(CASES):
        q, y = q_ref + rng.normal(0, 1e-3, model.n), rng.normal(0, 0.5, model.n)  # off the constraints
        q_ref_out, y_ref_out = project(model, q, y)
        q_k, y_k = q.copy(), y.copy()
        assert inplace.project(q_k, y_k, data, PROJECTION_ITER, w)
        np.testing.assert_allclose(q_k, q_ref_out, rtol=0, atol=1e-13)
        np.testing.assert_allclose(y_k, y_ref_out, rtol=0, atol=1e-11)
        assert np.abs(model.constraints(q_k)).max() < 1e-12  # and it projected


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("friction", FRICTIONS)
def test_plant_step_equals_the_python_steps(rng, name, substeps, friction):
    model, _, q_ref = system(name)
    data, w, rk = inplace.model_data(model, FRICTIONS[friction]), plant_work(model), np.empty((9, model.n))
    ref = Plant(model, substeps, compiled=False, friction=FRICTIONS[friction])
    for q, y in states(rng, model, q_ref):
        u = rng.normal(0, 0.05, model.l)
        q_k, y_k = q.copy(), y.copy()
        assert inplace.plant_step(q_k, y_k, u, 0.002, substeps, data, PROJECTION_ITER, rk, w)
        q_r, y_r = ref.step(q, y, u, 0.002)
        np.testing.assert_allclose(q_k, q_r, rtol=0, atol=1e-13)
        np.testing.assert_allclose(y_k, y_r, rtol=0, atol=1e-11)
        assert np.abs(q_k - q).max() > 0  # it moved


def test_a_singular_constraint_matrix_is_reported():
    model, _, q_ref = system("two_link")
    data, w = inplace.model_data(model), plant_work(model)
    assert not inplace.accelerations(np.zeros(model.n), np.zeros(model.n), np.zeros(model.l), data, np.empty(6), w)
