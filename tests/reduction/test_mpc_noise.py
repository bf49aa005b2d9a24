"""``mpc`` under encoder noise on the seed case (issue 19's targets), the numbers of docs/strategies.md.

Measured on the seed case (case C's setup, 0.04 N m; tail for t > 2 s, 10 s runs):

=======================  =========  =========  ===========  ==============  =========
sensing                  qp         mpc        mpc / qp     mpc[prio] s1    seed s1
=======================  =========  =========  ===========  ==============  =========
exact                    17.55 mm   6.31 mm    0.36         0.190 mm        0.188 mm
20 bits, backward diff.  17.56 mm   6.38 mm    0.36         0.190 mm        0.188 mm
20 bits, kalman          17.55 mm   6.33 mm    0.36         0.189 mm        0.188 mm
17 bits, backward diff.  17.86 mm   7.66 mm    0.43         0.192 mm        0.190 mm
17 bits, kalman          17.65 mm   6.76 mm    0.38         0.192 mm        0.188 mm
=======================  =========  =========  ===========  ==============  =========
"""

import numpy as np
import pytest
from bundled import run_setup

from dynamics.sensors import Sensors, resolution_from_bits
from reduction import simulate
from reduction.registry import get_strategy


def _tail(res, after=2.0):
    s = res.servo_error[res.t > after]
    return np.linalg.norm(s, axis=1).max(), np.abs(s[:, 0]).max()


@pytest.mark.slow
def test_at_20_bits_mpc_beats_the_best_per_step_strategy_and_priority_keeps_s1():
    """Issue 19: mpc's tail <= 0.7x the best per-step strategy's (measured 0.36x), priority's s1 within 0.5 mm of
    seed's (measured 0.001 mm apart), with 20-bit encoders and the Kalman estimator (about 2 min)."""
    case = run_setup("seed_cases", "C")
    setup = case.replace(
        measurement=Sensors(case.model, encoder_resolution=resolution_from_bits(20), estimator="kalman")
    )
    per_step = min(_tail(simulate(setup, get_strategy(name)()))[0] for name in ("qp", "wls", "seed"))
    mpc = _tail(simulate(setup, get_strategy("mpc")()))[0]
    assert mpc <= 0.5 * per_step
    prio_s1 = _tail(simulate(setup, get_strategy("mpc")(mode="priority")))[1]
    seed_s1 = _tail(simulate(setup, get_strategy("seed")()))[1]
    assert abs(prio_s1 - seed_s1) <= 0.05e-3
