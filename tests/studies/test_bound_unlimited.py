"""A grid point without torque limits has no bound: status ``unlimited``, no QP, the sweep's exit code 0."""

import numpy as np
import pandas as pd

from studies.bound import BOUND, UNLIMITED
from studies.cli import main

SPEC = """
name = "unlimited_bound"
[scenario]
trajectory = { kind = "arctan", width = 0.4, speed = 3.0, t_center = 1.0, x_center = 0.0, y = -0.6 }
h = 0.005
duration = 0.5
initial_state = { offset = [0.004, 0.012] }
[axes.product]
limits = [inf, 0.03]
[[strategies]]
name = "seed"
[bound]
enabled = true
max_iter = 3
"""


def test_the_unlimited_grid_point_is_skipped_and_the_limited_one_bounded(tmp_path):
    (tmp_path / "spec.toml").write_text(SPEC)
    assert main(["run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--quiet", "-j", "1"]) == 0
    table = pd.read_parquet(tmp_path / "out" / BOUND).set_index("limits")
    assert table.loc[np.inf, "status"] == "unlimited" and table.loc[np.inf, "message"] == UNLIMITED
    assert np.isnan(table.loc[np.inf, "ise_bound"]) and table.loc[np.inf, "iterations"] == 0
    assert table.loc[0.03, "status"] in ("converged", "iteration_limit") and table.loc[0.03, "ise_bound"] > 0
    assert main(["bound", str(tmp_path / "out"), "-j", "1"]) == 0  # not counted as a grid point without a bound
