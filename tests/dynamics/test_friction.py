"""Joint friction (:mod:`dynamics.friction`): its joint rates, its dissipation and its integration in the plant.

* ``w = H(q)^T y`` is the time derivative of the actuated joints' angles (central differences of
  :func:`dynamics.joints.joint_angles`), on the seed arm and on a closed chain;
* a coasting arm loses exactly the energy friction dissipates, ``int w^T tau(w) dt``, to the
  integrator's fourth order;
* a single bar on the ground coasts as the closed forms of viscous (exponential) and smooth Coulomb
  (``sinh(w / w_s)`` exponential) decay say;
* the compiled plant step equals the Python one with friction, and the friction-free step is
  bit-identical to the one without a friction argument;
* values are checked by name.
"""

import numpy as np
import pytest
from scipy.integrate import simpson

import dynamics
from dynamics import Friction, PlanarSystem, Plant, joint_rates, project
from dynamics.errors import ParameterError
from dynamics.joints import joint_angles
from dynamics.systems import get_system

SEED_Q0 = np.array([0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588])


def five_bar_state():
    """A consistent configuration of the five-bar (closed chain), from its assembly at rest."""
    entry = get_system("five_bar")
    model = entry.build()
    path = dynamics.make_path("arctan", width=0.2, speed=3.0, t_center=5.0, x_center=0.0, y=0.4)
    servo = entry.servo(model, path)
    return model, dynamics.assemble(model, servo, entry.guess, np.zeros(2))


def states(rng, model, q_ref, count=5):
    for _ in range(count):
        yield project(model, q_ref + rng.normal(0, 0.02, model.n), rng.normal(0, 0.5, model.n))


@pytest.mark.parametrize("system", ["two_link", "five_bar"])
def test_joint_rates_are_the_derivatives_of_the_joint_angles(rng, system):
    model, q_ref = (dynamics.two_link_arm(), SEED_Q0) if system == "two_link" else five_bar_state()
    actuated = [j for j in model.joints if j.actuated]
    assert len(actuated) == model.l
    eps = 1e-6
    for q, y in states(rng, model, q_ref):
        fd = (joint_angles(actuated, q + eps * y) - joint_angles(actuated, q - eps * y)) / (2 * eps)
        w = joint_rates(model, q, y)
        np.testing.assert_allclose(w, fd, rtol=1e-7, atol=1e-8)
        assert np.abs(w).min() > 1e-3  # not a trivial zero


def coast(model, friction, q, y, dt, duration, compiled=True):
    """The plant driven by no input: samples (K + 1, n) of q and y."""
    plant = Plant(model, 1, compiled=compiled, friction=friction)
    qs, ys = [q], [y]
    for _ in range(int(round(duration / dt))):
        q, y = plant.step(q, y, np.zeros(model.l), dt)
        qs.append(q)
        ys.append(y)
    return np.array(qs), np.array(ys)


def energy_balance(model, friction, q, y, dt):
    """``(lost, dissipated)`` (J): ``E(0) - E(T)`` and ``-int_0^T friction power dt`` (Simpson) of a 1 s coast."""
    qs, ys = coast(model, friction, q, y, dt, 1.0)
    energy = 0.5 * np.einsum("ki,ij,kj->k", ys, model.mass, ys)  # horizontal arm: kinetic only
    power = np.array([friction.power(model, a, v) for a, v in zip(qs, ys, strict=True)])
    return energy[0] - energy[-1], -simpson(power, dx=dt)


def test_a_coasting_arm_loses_the_energy_friction_dissipates(rng):
    model = dynamics.two_link_arm(gravity=0.0)
    q, y = project(model, SEED_Q0, rng.normal(0, 1.0, model.n))
    friction = Friction(viscous=[0.01, 0.005], coulomb=0.02, smoothing=0.05)
    e0 = 0.5 * y @ model.mass @ y
    errors = []
    for dt in (2e-3, 1e-3):
        lost, dissipated = energy_balance(model, friction, q, y, dt)
        assert lost > 0.5 * e0  # friction took most of it
        errors.append(abs(lost - dissipated) / lost)
    assert errors[1] < 1e-9, errors
    assert errors[0] / errors[1] > 8, errors  # fourth order: the mismatch is the integrator's


def single_bar(mass=0.3, length=0.5):
    """A bar turning about a ground pivot in a horizontal plane, driven from the ground; inertia m L^2 / 3."""
    bar = PlanarSystem("bar")
    base, tip = bar.point("base", fixed=(0.0, 0.0)), bar.point("tip")
    bar.torque("T", bar.bar(base, tip, length=length, mass=mass))
    return bar.build(), mass * length**2 / 3


@pytest.mark.parametrize("compiled", [True, False])
def test_viscous_friction_decays_the_joint_rate_exponentially(compiled):
    model, inertia = single_bar()
    length, w0, b = 0.5, 3.0, 0.02
    q, y = np.array([0.0, 0.0, length, 0.0]), np.array([0.0, 0.0, 0.0, length * w0])
    qs, ys = coast(model, Friction(viscous=b), q, y, 1e-3, 1.0, compiled)
    t = np.arange(len(qs)) * 1e-3
    w = np.array([joint_rates(model, a, v)[0] for a, v in zip(qs, ys, strict=True)])
    np.testing.assert_allclose(w, w0 * np.exp(-b * t / inertia), rtol=1e-9)
    assert w[-1] < 0.5 * w0  # it decayed


def test_smooth_coulomb_friction_follows_its_closed_form():
    """``I w' = -F_c tanh(w / w_s)`` gives ``sinh(w / w_s) = sinh(w0 / w_s) exp(-F_c t / (I w_s))``."""
    model, inertia = single_bar()
    length, w0, F_c, w_s = 0.5, 2.0, 0.04, 0.5
    q, y = np.array([0.0, 0.0, length, 0.0]), np.array([0.0, 0.0, 0.0, length * w0])
    qs, ys = coast(model, Friction(coulomb=F_c, smoothing=w_s), q, y, 1e-3, 1.0)
    t = np.arange(len(qs)) * 1e-3
    w = np.array([joint_rates(model, a, v)[0] for a, v in zip(qs, ys, strict=True)])
    exact = w_s * np.arcsinh(np.sinh(w0 / w_s) * np.exp(-F_c * t / (inertia * w_s)))
    np.testing.assert_allclose(w, exact, rtol=1e-9)
    assert w[-1] < 0.3 * w0


@pytest.mark.parametrize("substeps", [1, 3])
def test_the_compiled_plant_step_equals_the_python_one_with_friction(rng, substeps):
    model = dynamics.two_link_arm()
    friction = Friction(viscous=[0.05, 0.02], coulomb=[0.2, 0.1], smoothing=0.5)
    fast, ref = Plant(model, substeps, friction=friction), Plant(model, substeps, compiled=False, friction=friction)
    plain = Plant(model, substeps)
    for q, y in states(rng, model, SEED_Q0):
        u = rng.normal(0, 0.05, model.l)
        q_f, y_f = fast.step(q, y, u, 0.002)
        q_r, y_r = ref.step(q, y, u, 0.002)
        np.testing.assert_allclose(q_f, q_r, rtol=0, atol=1e-12)
        np.testing.assert_allclose(y_f, y_r, rtol=0, atol=1e-12)
        assert np.abs(y_f - plain.step(q, y, u, 0.002)[1]).max() > 1e-6  # friction acted


def test_without_friction_the_plant_step_is_unchanged(rng):
    model = dynamics.two_link_arm()
    for q, y in states(rng, model, SEED_Q0, 3):
        u = rng.normal(0, 0.05, model.l)
        for compiled in (True, False):
            a = Plant(model, 2, compiled=compiled).step(q, y, u, 0.002)
            b = Plant(model, 2, compiled=compiled, friction=None).step(q, y, u, 0.002)
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[1], b[1])


def test_torques_and_slopes():
    f = Friction(viscous=[0.1, 0.2], coulomb=[0.3, 0.0], smoothing=0.5)
    w = np.array([0.7, -1.3])
    np.testing.assert_allclose(f.torques(w), [0.1 * 0.7 + 0.3 * np.tanh(1.4), 0.2 * -1.3])
    eps = 1e-7
    np.testing.assert_allclose(f.slopes(w), (f.torques(w + eps) - f.torques(w - eps)) / (2 * eps), rtol=1e-7)
    model = dynamics.two_link_arm()
    q, y = project(model, SEED_Q0, np.ones(model.n))
    assert f.power(model, q, y) < 0  # it only dissipates


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"viscous": -0.1}, "viscous"),
        ({"viscous": [0.1, np.inf]}, "viscous"),
        ({"coulomb": "a lot"}, "coulomb"),
        ({"coulomb": [[0.1]]}, "coulomb"),
        ({"smoothing": 0.0}, "smoothing"),
        ({"smoothing": np.nan}, "smoothing"),
        ({"compensated": "yes"}, "compensated"),
    ],
)
def test_bad_values_are_refused_by_name(kwargs, field):
    with pytest.raises(ParameterError) as info:
        Friction(**kwargs)
    assert info.value.quantity == field


def test_lists_must_have_one_number_per_input_and_stiff_friction_is_refused():
    model = dynamics.two_link_arm()
    with pytest.raises(ParameterError, match="one per input") as info:
        Friction(viscous=[0.1, 0.1, 0.1]).check(model, SEED_Q0, 0.002)
    assert info.value.quantity == "viscous"
    stiff = Friction(coulomb=0.2, smoothing=0.01)  # slope 20 N m s/rad on the seed arm: ~2800 1/s
    assert stiff.stiffness(model, SEED_Q0) * 0.002 > 2.785  # beyond RK4's stability interval
    with pytest.raises(ParameterError, match="unstable") as info:
        stiff.check(model, SEED_Q0, 0.002)
    assert info.value.quantity == "smoothing"
    stiff.check(model, SEED_Q0, 0.002 / 3)  # three substeps integrate it


def test_a_model_with_friction_has_the_numba_types_of_one_without():
    """One compiled loop serves runs with and without friction: a read-only coefficient array (a broadcast
    view) would be typed apart by numba and compile the whole loop again (about a minute per variant)."""
    from numba import typeof

    from dynamics.compiled import model_data

    model = dynamics.two_link_arm()
    for friction in (Friction(viscous=0.001, coulomb=0.003), Friction(viscous=[0.005, 0.003], coulomb=[0.01, 0.006])):
        assert typeof(model_data(model, friction)) == typeof(model_data(model, None))
