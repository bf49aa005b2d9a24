"""The compiled closed loop against the Python one, its reference (reduction/loop/engine.py).

For every system and every built-in per-step strategy both engines run the
same saturated scenario; trajectories agree to 1e-9 (m, m/s, N m) and held
flags, reduction rounds, statuses and messages are the same, on failing
runs too.  The scenarios are the bundled studies' with the arctan centred
at t = 1.5 s, so 3 s hold the whole saturated episode.
"""

import numpy as np
import pytest
from bundled import scenario

from dynamics import Friction, Measurement, make_path
from dynamics.errors import ParameterError
from dynamics.systems import assemble, get_system
from reduction import RunSetup, simulate
from reduction.registry import get_strategy

#: (study, torque limit (N m)): one per system, every limit reached
SYSTEMS = [
    ("seed_cases", 0.03),
    ("sns_oblique", 0.03),
    ("five_bar", 0.015),
    ("three_link", 0.04),
    ("passive_elbow", 0.2),
]
STRATEGIES = [
    ("none", {}),
    ("seed", {}),
    ("row-drop", {}),
    ("row-drop", {"mode": "priority", "priority": []}),
    ("wls", {}),
    ("wls", {"form": "redistributed"}),
    ("qp", {}),
]
TOL = 1e-9


def study_setup(study, limits, t_center=1.5, duration=3.0, speed=None, **over):
    """The :class:`~reduction.RunSetup` of a bundled study's scenario (its first grid point), path re-centred."""
    sc = scenario(study)
    system = get_system(sc.get("system", "two_link"))
    params = {k.split(".", 1)[1]: v for k, v in sc.items() if k.startswith("system_params.")}
    model = system.build(**{**sc.get("system_params", {}), **params})
    traj = {**sc["trajectory"], "t_center": t_center, **({} if speed is None else {"speed": speed})}
    servo = system.servo(model, make_path(traj.pop("kind"), **traj))
    init = sc["initial_state"]
    q0 = np.asarray(init["q"], float) if "q" in init else assemble(model, servo, system.guess, init["offset"])
    kw = dict(model=model, servo=servo, q0=q0, h=0.002, duration=duration, limits=limits, priority=sc.get("priority"))
    kw.update(P=sc["gains"]["P"], D=sc["gains"]["D"])
    return RunSetup(**{**kw, **over})


def both(setup, strategy=None, params=None, measurement=None):
    """The run by each engine (a fresh strategy each; the setup gives each run a fresh measurement)."""
    runs = []
    if measurement is not None:
        setup = setup.replace(measurement=Measurement(**measurement))
    for engine in ("python", "compiled"):
        s = None if strategy is None else get_strategy(strategy)(**(params or {}))
        runs.append(simulate(setup, s, engine=engine))
    return runs


def assert_same_run(py, cc):
    assert (py.engine, cc.engine) == ("python", "compiled")
    assert (cc.status, cc.message) == (py.status, py.message)
    assert cc.t.size == py.t.size
    for name in ("q", "y", "u_cmd", "u", "servo_error"):
        a, b = getattr(py, name), getattr(cc, name)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        np.testing.assert_allclose(b, a, rtol=0, atol=TOL, equal_nan=True, err_msg=name)
    np.testing.assert_array_equal(cc.held, py.held)
    np.testing.assert_array_equal(cc.reduction_rounds, py.reduction_rounds)
    np.testing.assert_allclose(cc.servo_cost, py.servo_cost, rtol=1e-6, atol=1e-12)
    assert cc.strategy_info == py.strategy_info
    assert (cc.strategy_calls, cc.qp_solves) == (py.strategy_calls, py.qp_solves)


@pytest.mark.parametrize("study, limits", SYSTEMS, ids=[s for s, _ in SYSTEMS])
def test_every_builtin_strategy_runs_the_same_in_both_engines(study, limits):
    kw = study_setup(study, limits)
    for name, params in STRATEGIES:
        py, cc = both(kw, name, params)
        assert py.status == "ok", (name, py.message)
        assert_same_run(py, cc)
        if name != "none":  # a run the reduction shaped, not a trivially equal one
            assert py.held.sum() >= 50, name
            assert np.abs(py.servo_cost).max() > 0, name


def test_newton_iterations_agree_but_where_a_residual_sits_at_the_tolerance():
    """Iteration counts may differ by one where a residual lands within round-off of TOL; almost nowhere."""
    py, cc = both(study_setup("seed_cases", 0.03), "qp")
    differ = cc.newton_iterations != py.newton_iterations
    assert differ.mean() < 0.01
    assert np.abs(cc.newton_iterations - py.newton_iterations).max() <= 1


@pytest.mark.parametrize(
    "measurement",
    [
        {"kind": "exact"},
        {"noise": 3e-5, "seed": 4},
        {"noise": 1e-6, "quantization": 1e-5, "seed": 2},
    ],
    ids=["exact", "noise", "noise+quantization"],
)
def test_measurements_run_the_same(measurement):
    py, cc = both(study_setup("seed_cases", 0.03, duration=2.0), "seed", measurement=measurement)
    assert_same_run(py, cc)
    assert py.held.any()


@pytest.mark.parametrize("name, params", [("seed", {}), ("row-drop", {"mode": "priority"}), ("row-drop", {})])
def test_a_run_priority_other_than_the_row_order_runs_the_same(name, params):
    """Priority (1, 0): s2 first; ``row-drop`` in priority mode without its own order takes the run's."""
    py, cc = both(study_setup("seed_cases", 0.03, duration=2.0, priority=[1, 0]), name, params)
    assert_same_run(py, cc)
    assert py.held.any()


def test_plant_mismatch_substeps_and_weights_run_the_same():
    mismatch = get_system("two_link").build(m2=0.24)
    kw = study_setup("seed_cases", [0.03, 0.05], duration=2.0, weights=[1.0, 4.0], plant_substeps=3)
    kw = kw.replace(plant_model=mismatch)
    py, cc = both(kw, "qp", {"regularization": 1e-4})
    assert_same_run(py, cc)
    assert py.held.any()


@pytest.mark.parametrize(
    "name, compensated",
    [
        pytest.param(name, comp, id=f"{name}-{'compensated' if comp else 'plant-only'}",
                     marks=() if (name, comp) in (("seed", False), ("qp", True)) else (pytest.mark.slow,))
        for name in ("none", "seed", "qp") for comp in (False, True)
    ],
)  # fmt: skip
def test_joint_friction_runs_the_same(name, compensated):
    """Friction in the plant (and in the controller's CTC step when compensated), per-input coefficients."""
    friction = Friction(viscous=[0.005, 0.003], coulomb=[0.01, 0.006], smoothing=0.05, compensated=compensated)
    kw = study_setup("seed_cases", 0.03, plant_substeps=2, friction=friction)
    py, cc = both(kw, name)
    assert py.status == "ok", py.message
    assert_same_run(py, cc)
    free = both(kw.replace(friction=None), name)[0]
    assert np.abs(py.q - free.q).max() > 1e-5  # friction changed the run
    if name != "none":
        assert py.held.sum() >= 50


@pytest.mark.parametrize("speed, stage", [(1.0, "reduced step (seed): "), (3.0, "Newton did not")])
def test_failing_runs_fail_alike(speed, stage):
    """The limits study at |u| <= 0.02 N m with 10 um of noise: the seed's run ends with Newton failing."""
    kw = study_setup("limits", 0.02, t_center=5.0, duration=10.0, speed=speed)
    py, cc = both(kw, "seed", measurement={"noise": 1e-5})
    assert py.status == "newton_failed" and py.message.startswith(stage)
    assert_same_run(py, cc)
    np.testing.assert_array_equal(cc.newton_iterations, py.newton_iterations)  # the failing step's count too


def test_auto_falls_back_to_python_and_compiled_says_why():
    kw = study_setup("seed_cases", 0.03, duration=0.1)
    assert simulate(kw).engine == "compiled"
    assert simulate(kw, strategy=get_strategy("seed")()).engine == "compiled"
    assert simulate(kw, strategy=get_strategy("lex")()).engine == "python"
    with pytest.raises(ParameterError, match="engine: .*strategy 'lex'"):
        simulate(kw, strategy=get_strategy("lex")(), engine="compiled")
    with pytest.raises(ParameterError, match=r"engine: expected one of \['auto', 'compiled', 'python'\]"):
        simulate(kw, engine="numba")


def test_a_parameter_the_kernel_does_not_honour_runs_python_or_is_refused():
    """``qp`` with a library backend: its own solver, not the kernel's active set; a subclass: its own ``reduce``."""
    kw = study_setup("seed_cases", 0.03, duration=0.1)
    assert simulate(kw, strategy=get_strategy("qp")()).engine == "compiled"
    assert simulate(kw, strategy=get_strategy("qp")(backend="daqp")).engine == "python"
    with pytest.raises(ParameterError, match=r"engine: .*strategy 'qp' .*backend='daqp'"):
        simulate(kw, strategy=get_strategy("qp")(backend="daqp"), engine="compiled")

    class Seed2(get_strategy("seed")):
        def reduce(self, task):
            return super().reduce(task)

    assert simulate(kw, strategy=Seed2()).engine == "python"
    with pytest.raises(ParameterError, match="engine: .*Seed2"):
        simulate(kw, strategy=Seed2(), engine="compiled")


def test_the_compiled_kernel_modules_are_the_hashed_sources():
    """The cache digest (``KERNEL_MODULES``) and a run's kernel digest (``KERNEL_SOURCES``) name the same files."""
    import inspect
    from pathlib import Path

    from reduction.loop.choice import KERNEL_SOURCES
    from reduction.loop.engine import KERNEL_MODULES

    assert [Path(inspect.getfile(m)).resolve() for m in KERNEL_MODULES] == list(KERNEL_SOURCES["compiled"])


def test_a_reduced_solve_starts_from_the_linear_prediction(mid_run_state):
    """Both loops start a reduced solve at ``w* - X du`` with ``S B du = 0``: second-order close, fewer iterations."""
    from dynamics import CTCStep

    kw, q0, y0, t = mid_run_state
    ctc = CTCStep(kw.model, kw.servo, kw.P, kw.D, kw.h)
    full = ctc.solve(q0, y0, t)
    B, X = ctc.task_linearization(q0, y0, t, full)
    np.testing.assert_allclose(B, ctc.servo_sensitivity(q0, y0, t, full), rtol=1e-12)
    held, values, S = np.array([True, False]), np.array([0.04, 0.0]), np.eye(2)[[0]]  # T1* is about 0.07 N m
    start = ctc.predicted_start(full, X, B, held, values, S)
    predicted = ctc.solve(q0, y0, t, start, held, values, S)
    plain = ctc.solve(q0, y0, t, (full.y, full.lam, full.u), held, values, S)
    assert predicted.converged and plain.converged
    np.testing.assert_allclose(predicted.u, plain.u, rtol=0, atol=1e-9)
    assert predicted.history[0] < 1e-2 * plain.history[0]
    assert predicted.iterations < plain.iterations
