"""A model with quadratic input columns runs the same in both engines (and as the unfused generic code).

The seed arm with a random symmetric ``W`` (:mod:`quadratic`) on the
saturated seed scenario: the compiled loop against the Python loop for the
per-step strategies and ``mpc`` (trajectories to 1e-9 as in
``test_engines.py`` and ``test_mpc_engines.py``), the compiled preview
against the Python one, and the Python loop on the fused dense kernels
against the Python loop on the generic model-interface code.
"""

import numpy as np
import pytest
from quadratic import unfused, with_quadratic_inputs
from test_engines import TOL, assert_same_run, both, study_setup
from test_mpc_engines import assert_same_mpc_run, both_engines

from dynamics.model import fused
from reduction import simulate
from reduction.loop.choice import compiled_reason
from reduction.registry import get_strategy


def quadratic_setup(duration=2.0):
    setup = study_setup("seed_cases", 0.03, duration=duration)
    return setup.replace(model=with_quadratic_inputs(setup.model, seed=5, scale=0.3))


def test_the_compiled_loop_takes_the_model():
    setup = quadratic_setup()
    assert setup.model.W is not None and fused(setup.model)
    assert compiled_reason(setup, get_strategy("qp")()) is None


@pytest.mark.parametrize("name, params", [("none", {}), ("seed", {}), ("row-drop", {}), ("wls", {}), ("qp", {})])
def test_per_step_strategies_run_the_same_in_both_engines(name, params):
    py, cc = both(quadratic_setup(), name, params)
    assert py.status == "ok", py.message
    assert_same_run(py, cc)
    if name != "none":
        assert py.held.sum() >= 50, name


def test_mpc_runs_the_same_in_both_engines():
    assert_same_mpc_run(*both_engines(quadratic_setup(2.4), {}))


def test_the_compiled_preview_is_the_python_one():
    from reduction.loop.preview import nominal_preview

    setup = quadratic_setup()
    py, cc = (nominal_preview(setup, engine=e) for e in ("python", "compiled"))
    np.testing.assert_allclose(cc.u_ref, py.u_ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(cc.B_ref, py.B_ref, rtol=0, atol=1e-12 * np.abs(py.B_ref).max())


@pytest.mark.parametrize("name", ["seed", "qp"])
def test_the_fused_kernels_run_as_the_generic_code(name):
    """The Python loop on the unfused model interface (``residual_jacobian``, the generic solve) is the reference."""
    setup = quadratic_setup()
    ref = simulate(setup.replace(model=unfused(setup.model)), get_strategy(name)(), engine="python")
    cc = simulate(setup, get_strategy(name)(), engine="compiled")
    assert (ref.status, cc.status) == ("ok", "ok") and ref.held.sum() >= 50
    for key in ("q", "y", "u"):
        np.testing.assert_allclose(getattr(cc, key), getattr(ref, key), rtol=0, atol=TOL, err_msg=key)
    np.testing.assert_array_equal(cc.held, ref.held)
    planar = simulate(setup.replace(model=study_setup("seed_cases", 0.03).model), get_strategy(name)())
    assert np.nanmax(np.abs(planar.u - cc.u)) > 1e-3  # W changes the run: the comparison sees it
