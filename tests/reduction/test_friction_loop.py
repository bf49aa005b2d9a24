"""Joint friction in the closed loop: the seed's case A with the plant's friction uncompensated and compensated.

Friction of the size of a small geared joint (``b`` = 0.05 N m s/rad, ``F_c`` = 0.2 N m, five
times the seed's 0.04 N m torques) on the seed arm.  Measured (10 s, h = 2 ms, compiled loop):
tail (t >= 8 s) max |s| 1.83e-6 m without friction, 1.82e-6 m compensated, 4.89e-2 m plant-only.
"""

import numpy as np
import pytest
from bundled import run_setup

from dynamics import Friction
from dynamics.errors import ParameterError
from reduction import simulate
from reduction.offline import offline_optimum

FRICTION = dict(viscous=0.05, coulomb=0.2, smoothing=0.05)


def tail_error(setup, t_from=8.0):
    run = simulate(setup)
    assert run.status == "ok", run.message
    assert run.engine == "compiled"  # compensation has its kernels too
    return np.linalg.norm(run.servo_error[run.t >= t_from], axis=1).max()


def test_compensated_friction_tracks_like_no_friction_and_uncompensated_does_not():
    case_a = run_setup("seed_cases", "A")
    none = tail_error(case_a)
    plant_only = tail_error(case_a.replace(friction=Friction(**FRICTION)))
    compensated = tail_error(case_a.replace(friction=Friction(**FRICTION, compensated=True)))
    # measured: compensated / none = 0.99, plant-only / none = 2.7e4
    assert compensated < 1.1 * none
    assert plant_only > 1e3 * none
    assert plant_only > 1e-2  # centimetres: the controller fights a friction it does not know


def test_the_setup_refuses_friction_its_plant_cannot_take():
    case_a = run_setup("seed_cases", "A")
    with pytest.raises(ParameterError, match=r"^friction\.viscous: expected one number or 2"):
        case_a.replace(friction=Friction(viscous=[0.1, 0.1, 0.1]))
    with pytest.raises(ParameterError, match=r"^friction\.smoothing: .*unstable.*expected 3 times"):
        case_a.replace(friction=Friction(coulomb=0.2, smoothing=0.01))
    case_a.replace(friction=Friction(coulomb=0.2, smoothing=0.01), plant_substeps=3)  # substeps take it
    with pytest.raises(ParameterError, match=r"^friction: expected a dynamics.Friction"):
        case_a.replace(friction={"viscous": 0.1})


def test_the_offline_optimum_refuses_friction():
    setup = run_setup("seed_cases", "C", duration=0.1, friction=Friction(viscous=0.01))
    with pytest.raises(ParameterError, match="^friction: "):
        offline_optimum(setup, np.zeros((setup.n_steps, 2)))
