"""Every system: dynamics against an independent numerical derivation, Jacobians, loop closure.

The independent check does not use the model's mass matrix, input matrix or
gravity force: it recomputes the kinetic energy by Gauss quadrature along
each bar, the input power from the bars' angular velocities and the gravity
power from the bars' centres, and then requires the Lagrange-d'Alembert
principle (virtual power in every admissible direction vanishes) and the
constraints at acceleration level.  Those fix the accelerations uniquely.
"""

import numpy as np
import pytest

from dynamics import CTCStep, make_path, passive_elbow, project, two_link_arm
from dynamics.model import ConstrainedModel
from dynamics.systems import SYSTEMS, assemble
from reduction import RunSetup, simulate

NAMES = sorted(name for name, entry in SYSTEMS.items() if entry.build().dim == 2)  # spatial: test_spatial_*.py
GAUSS = (np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)]) + 1) / 2, np.array([5, 8, 5]) / 18


def bars_of(model):
    """(a, b, mass) of each bar, read from the system's parameters, not from M."""
    p = model.parameters
    return {
        "two_link": lambda: [(0, 1, p["m1"]), (1, 2, p["m2"])],
        "passive_elbow": lambda: [(0, 1, p["m1"]), (1, 2, p["m2"])],
        "three_link": lambda: [(0, 1, p["m1"]), (1, 2, p["m2"]), (2, 3, p["m3"])],
        "five_bar": lambda: [(0, 2, p["m1"]), (1, 3, p["m1"]), (2, 4, p["m2"]), (3, 4, p["m2"])],
    }[model.name]()


def actuated_bars(model):
    """(bar, reaction bar or None) per input, as the system's docstring says."""
    return {
        "two_link": [(0, None), (1, 0)],
        "passive_elbow": [(0, None)],
        "three_link": [(0, None), (1, 0), (2, 1)],
        "five_bar": [(0, None), (1, None)],
    }[model.name]


def random_state(rng, name, model):
    entry = SYSTEMS[name]
    q = np.asarray(entry.guess, float) + rng.normal(0, 0.03, model.n)
    for _ in range(5):  # each projection does a few Gauss-Newton steps
        q = project(model, q, np.zeros(model.n))[0]
    assert np.abs(model.constraints(q)).max() < 1e-14
    y = project(model, q, rng.normal(0, 1.0, model.n))[1]
    return q, y


def omega(q, y, a, b):
    d, v = q[2 * b : 2 * b + 2] - q[2 * a : 2 * a + 2], y[2 * b : 2 * b + 2] - y[2 * a : 2 * a + 2]
    return (d[0] * v[1] - d[1] * v[0]) / (d @ d)


@pytest.mark.parametrize("name", NAMES)
def test_accelerations_satisfy_lagrange_dalembert_with_independent_energy_and_power(rng, name):
    model = SYSTEMS[name].build(gravity=3.7)
    g = 3.7
    for _ in range(10):
        q, y = random_state(rng, name, model)
        u = rng.normal(0, 0.1, model.l)
        qdd, _ = model.accelerations(q, y, u)
        # kinetic energy by quadrature along each bar (exact for the quadratic integrand)
        T = 0.0
        for a, b, mass in bars_of(model):
            for s, w in zip(*GAUSS):
                v = (1 - s) * y[2 * a : 2 * a + 2] + s * y[2 * b : 2 * b + 2]
                T += 0.5 * mass * w * v @ v
        assert 0.5 * y @ model.mass @ y == pytest.approx(T, rel=1e-12)
        # generalized force Q + H u from power, in every admissible direction w
        Phi = model.constraint_jacobian(q)
        N = np.linalg.svd(Phi)[2][np.linalg.matrix_rank(Phi) :].T  # null space basis
        bars = bars_of(model)
        for w in N.T:
            power = sum(
                u[j] * (omega(q, w, *bars[bar][:2]) - (omega(q, w, *bars[r][:2]) if r is not None else 0.0))
                for j, (bar, r) in enumerate(actuated_bars(model))
            )
            power -= g * sum(m * 0.5 * (w[2 * a + 1] + w[2 * b + 1]) for a, b, m in bars)
            # Lagrange-d'Alembert: w . (M qdd) equals the virtual power of the applied forces
            assert w @ model.mass @ qdd == pytest.approx(power, rel=1e-9, abs=1e-12)
        # constraints at acceleration level: d^2/dt^2 |r_b - r_a|^2 = 2 (|v|^2 + d . a) = 0 per bar
        for a, b, _ in bars:
            d, v = q[2 * b : 2 * b + 2] - q[2 * a : 2 * a + 2], y[2 * b : 2 * b + 2] - y[2 * a : 2 * a + 2]
            acc = qdd[2 * b : 2 * b + 2] - qdd[2 * a : 2 * a + 2]
            assert v @ v + d @ acc == pytest.approx(0.0, abs=1e-10 * (1 + v @ v))
        fixed = [k for k, name in enumerate(model.point_names) if name in ("base", "A", "B")]
        np.testing.assert_allclose([qdd[2 * k : 2 * k + 2] for k in fixed], 0.0, atol=1e-12)


def test_passive_elbow_is_the_two_link_arm_without_T2(rng):
    pe, arm = passive_elbow(), two_link_arm(gravity=9.81)
    for _ in range(10):
        q, y = random_state(rng, "two_link", arm)
        T1 = rng.normal(0, 0.2)
        np.testing.assert_allclose(
            pe.accelerations(q, y, np.array([T1]))[0],
            arm.accelerations(q, y, np.array([T1, 0.0]))[0],
            rtol=1e-12,
            atol=1e-12,
        )


def fd(f, x, e=1e-6):
    return np.array([(f(x + e * d) - f(x - e * d)) / (2 * e) for d in np.eye(x.size)]).T


@pytest.mark.parametrize("name", NAMES)
def test_jacobians_against_finite_differences(rng, name):
    model = SYSTEMS[name].build(gravity=2.0)
    q, y = random_state(rng, name, model)
    lam, u = rng.normal(0, 1, model.m), rng.normal(0, 0.1, model.l)
    np.testing.assert_allclose(model.constraint_jacobian(q), fd(model.constraints, q), atol=1e-8)
    np.testing.assert_allclose(
        model.constraint_hessian_product(q, lam), fd(lambda x: model.constraint_jacobian(x).T @ lam, q), atol=1e-7
    )
    np.testing.assert_allclose(model.input_matrix_jacobian(q, u), fd(lambda x: model.input_matrix(x) @ u, q), atol=1e-7)
    np.testing.assert_allclose(
        model.accelerations(q, y, u)[0], ConstrainedModel.accelerations(model, q, y, u)[0], rtol=1e-11, atol=1e-11
    )
    servo = SYSTEMS[name].servo(model, make_path("arctan"))
    ctc = CTCStep(model, servo, 25.0, 10.0, 0.002)
    x = np.concatenate([y, lam, u])
    n, m = model.n, model.m

    def R(x):
        return ctc.residual_jacobian(q, y * 0.9, 4.7, x[:n], x[n : n + m], x[n + m :], jacobian=False)[0]

    R0, J = ctc.residual_jacobian(q, y * 0.9, 4.7, x[:n], x[n : n + m], x[n + m :])
    scale = np.abs(J).max(axis=1, keepdims=True)
    np.testing.assert_allclose(fd(R, x) / scale, J / scale, atol=1e-7)
    R1, J1 = ctc._fused_residual(q, y * 0.9, 4.7, x[:n], x[n : n + m], x[n + m :])
    np.testing.assert_allclose(R1, R0, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(J1, J, rtol=1e-12, atol=1e-10)


def default_run(name, **over):
    """The first grid point of a bundled system study, run with the ``seed`` strategy."""
    from bundled import run_setup

    from reduction.registry import make_strategy

    setup = run_setup(name, **over)
    return setup, simulate(setup, make_strategy("seed"))


def test_five_bar_loop_closure_holds_to_round_off_over_a_run():
    setup, res = default_run("five_bar")
    assert res.status == "ok"
    model = setup.model
    phi = np.array([model.constraints(q) for q in res.q])
    assert np.abs(phi).max() < 1e-13
    # the loop is closed: both distal bars end at the same end point, at their lengths
    E, C, D = model.point(res.q, "end"), model.point(res.q, "C"), model.point(res.q, "D")
    np.testing.assert_allclose(np.hypot(*(E - C).T), 0.35, atol=1e-13)
    np.testing.assert_allclose(np.hypot(*(E - D).T), 0.35, atol=1e-13)


@pytest.mark.parametrize("name", ["five_bar", "three_link", "passive_elbow"])
def test_default_scenario_runs_and_reaches_the_limits(name):
    _, res = default_run(name)
    assert res.status == "ok", res.message
    assert res.held.any(axis=0)[0]  # the first actuator saturates and is held
    assert np.nanmax(np.abs(res.u)) <= np.max(res.upper)


def test_passive_elbow_shows_internal_dynamics():
    kw, res = default_run("passive_elbow", limits=0.25)
    # the one servo row is tracked (elbow x on the path) while bar 2 swings freely by > 10 degrees
    model = kw.model
    d = model.point(res.q, "end") - model.point(res.q, "elbow")
    swing = np.degrees(np.arctan2(d[:, 0], -d[:, 1]))
    assert np.ptp(swing[res.t > 6]) > 10.0
    assert res.held[:, 0].sum() > 50  # T1 saturated during the move
    assert np.abs(res.servo_error[res.t >= 8, 0]).max() < 1e-3


@pytest.mark.parametrize(
    "name, path, where",
    [
        ("five_bar", dict(kind="arctan", width=0.2, y=0.65), "base joint"),
        ("three_link", dict(kind="arctan", width=0.4, y=-0.9), "(wrist)"),
        (
            "passive_elbow",
            dict(kind="quintic", start=(0.0, -0.4), end=(0.5, -0.4), t_start=1.0, t_end=3.0),
            "bar 1 reaches",
        ),
    ],
)
def test_unreachable_path_is_refused_with_time_and_point(name, path, where):
    from dynamics.errors import WorkspaceError

    entry = SYSTEMS[name]
    model = entry.build()
    servo = entry.servo(model, make_path(**path))
    q0 = np.asarray(entry.guess, float)
    with pytest.raises(WorkspaceError, match=r"at t=[0-9.]+ s: point \(") as err:
        simulate(RunSetup(model, servo, q0, h=0.002, duration=5.0, P=25.0, D=10.0))
    assert where in str(err.value)


@pytest.mark.parametrize("name", NAMES)
def test_assembly_gives_the_requested_initial_errors(name):
    entry = SYSTEMS[name]
    model = entry.build()
    servo = entry.servo(model, make_path("arctan", **({"y": 0.4, "width": 0.2} if name == "five_bar" else {})))
    offset = np.r_[0.004, 0.012, 0.0][: servo.l]
    q = assemble(model, servo, entry.guess, offset)
    np.testing.assert_allclose(model.constraints(q), 0, atol=1e-13)
    np.testing.assert_allclose(servo.value(q, 0.0), offset, atol=1e-13)


def test_two_link_through_the_builder_is_the_seed_arm_written_out():
    """M, phi (seed eq. 8) and H of the seed arm, by hand, against the builder's model."""
    m1, m2, L1, L2 = 0.2, 0.3, 0.4, 0.5
    arm = two_link_arm(m1=m1, m2=m2, L1=L1, L2=L2)
    I = np.eye(2)
    M = np.block(
        [
            [m1 / 3 * I, m1 / 6 * I, 0 * I],
            [m1 / 6 * I, (m1 / 3 + m2 / 3) * I, m2 / 6 * I],
            [0 * I, m2 / 6 * I, m2 / 3 * I],
        ]
    )
    np.testing.assert_allclose(arm.mass, M, rtol=1e-15)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x1, y1, x2, y2, x3, y3 = q = rng.normal(size=6)
        phi = [x1, y1, (x2 - x1) ** 2 + (y2 - y1) ** 2 - L1**2, (x3 - x2) ** 2 + (y3 - y2) ** 2 - L2**2]
        np.testing.assert_allclose(arm.constraints(q), phi, rtol=1e-13, atol=1e-15)
        w1 = np.array([y2 - y1, -(x2 - x1), -(y2 - y1), x2 - x1, 0, 0]) / L1**2
        w2 = np.array([0, 0, y3 - y2, -(x3 - x2), -(y3 - y2), x3 - x2]) / L2**2
        np.testing.assert_allclose(arm.input_matrix(q), np.column_stack([w1, w2 - w1]), rtol=1e-13, atol=1e-15)


def test_rotated_task_rows_are_the_same_task_in_other_axes():
    """two_link_rotated: phi_s = R^T (r_end - r_d); 0 degrees is the seed arm's servo; CTC is unchanged."""
    from dynamics.systems import rotated_two_link

    path = make_path("arctan")
    base = SYSTEMS["two_link"]
    arm = base.build()
    plain = base.servo(arm, path)
    entry = SYSTEMS["two_link_rotated"]
    same = entry.servo(entry.build(rotation=0.0), path)
    q, t = np.asarray(base.guess, float), 4.7
    np.testing.assert_array_equal(same.G, plain.G)
    np.testing.assert_array_equal(same.value(q, t), plain.value(q, t))
    model = rotated_two_link(rotation=30.0)
    assert model.name == "two_link" and model.parameters["rotation"] == 30.0
    rot = entry.servo(model, path)
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    R = np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(rot.value(q, t), R.T @ plain.value(q, t), atol=1e-15)
    np.testing.assert_allclose(rot.velocity_term(t), R.T @ plain.velocity_term(t), atol=1e-15)
    np.testing.assert_allclose(rot.bias(q, q, t), R.T @ plain.bias(q, q, t), atol=1e-15)
    q0 = [0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588]
    runs = [simulate(RunSetup(model, sv, q0, h=0.002, duration=1.0, P=25, D=10)) for sv in (plain, rot)]
    np.testing.assert_allclose(runs[1].u_cmd, runs[0].u_cmd, rtol=0, atol=1e-9)  # Newton tolerance
    np.testing.assert_allclose(runs[1].servo_error, runs[0].servo_error @ R, rtol=0, atol=1e-11)
