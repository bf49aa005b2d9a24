"""Preloaded by the local pool's fork server: imports and compiled kernels ready.

Importing this module imports the runner and runs a 10-step simulation, so
numba's kernels are loaded once in the server instead of in every worker.
"""

import numpy as np
import pandas  # noqa: F401  (the runner imports it at the first stored run, not at its own import)

from dynamics import ArctanPath, PointTracking, two_link_arm
from reduction import simulate
from studies import runner  # noqa: F401

_arm = two_link_arm()
simulate(
    _arm,
    PointTracking(_arm.n, 2, ArctanPath()),
    np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588]),
    h=0.002,
    duration=0.02,
    P=25.0,
    D=10.0,
)
