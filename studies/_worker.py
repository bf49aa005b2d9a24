"""Preloaded by the local pool's fork server: imports and compiled kernels ready.

Importing this module imports the runner and the storage, runs a 2.1 s
simulation and its path metrics, so numba's kernels (the closed loop's and
the nearest-path-point search's) are loaded once in the server instead of in
every worker.  In the server it first makes Ctrl-C ignored, so neither the
server nor a worker it forks prints a traceback when the terminal's Ctrl-C
reaches the whole process group.
"""

import signal
import sys

if any("multiprocessing.forkserver" in arg for arg in sys.orig_argv):
    # In the fork server (preloading this module): ignore Ctrl-C from here on.  The server's workers
    # inherit the handler it had when its preload ended, so they ignore it from their first instruction
    # (not only once the pool's initializer runs); the main process handles Ctrl-C and ends them.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

import numpy as np  # noqa: E402
import pandas  # noqa: F401, E402  (the runner imports it at the first stored run, not at its own import)
import pyarrow.parquet  # noqa: F401, E402  (the part files)

from dynamics import ArctanPath, PointTracking, two_link_arm  # noqa: E402
from reduction import RunSetup, simulate  # noqa: E402
from studies import runner  # noqa: F401, E402
from studies.metrics import path_metrics  # noqa: E402

_arm = two_link_arm()
_servo = PointTracking(_arm.n, 2, ArctanPath())
_res = simulate(
    RunSetup(
        _arm,
        _servo,
        np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588]),
        h=0.002,
        duration=2.1,
        P=25.0,
        D=10.0,
    )
)
path_metrics(_res, lambda t: _servo.reference(t)[0][:, :2])
