"""A plugin that fails inside a study: its runs are recorded with the reason, the sweep goes on."""

import pandas as pd

from studies.cli import main

PLUGIN = """
from reduction import ReductionStrategy

class Broken(ReductionStrategy):
    name = "broken"
    def reduce(self, task):
        raise RuntimeError("plugin bug")
"""


SWEEP = """
name = "sweep"
plugins = ["broken.py"]

[scenario]
trajectory = { kind = "arctan", speed = 3.0 }
limits = 0.04
duration = 5.0
initial_state = { q = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588] }

[[strategies]]
name = "broken"

[[strategies]]
name = "seed"
"""


def test_failing_plugin_run_is_recorded_and_the_sweep_continues(tmp_path):
    (tmp_path / "broken.py").write_text(PLUGIN)
    spec = tmp_path / "sweep.toml"
    spec.write_text(SWEEP)
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 1
    runs = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    assert runs.loc["broken", "status"] == "strategy_failed"
    assert "'broken'" in runs.loc["broken", "message"] and "plugin bug" in runs.loc["broken", "message"]
    assert runs.loc["seed", "status"] == "ok"
