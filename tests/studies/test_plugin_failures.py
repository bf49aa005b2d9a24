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


MISBEHAVING = """
import numpy as np
from reduction import Reduction, ReductionStrategy


class ResetRaises(ReductionStrategy):
    name = "reset-raises"
    def reset(self, run):
        self.table = {}
        return self.table["horizon"]  # KeyError on this line
    def reduce(self, task):
        return Reduction.keep_all(task.l)


class _Returns(ReductionStrategy):
    def reduce(self, task):
        held, values = task.clamped()
        red = Reduction.keep_rows(held, values, task.priority[: int((~held).sum())], task.l)
        return self.spoil(red)


class StringValues(_Returns):
    name = "string-values"
    def spoil(self, red):
        return Reduction(red.held, red.values.astype(str), red.S)


class IntegerHeld(_Returns):
    name = "integer-held"
    def spoil(self, red):
        return Reduction(red.held.astype(int), red.values, red.S)


class ShortValues(_Returns):
    name = "short-values"
    def spoil(self, red):
        return Reduction(red.held, red.values[:1], red.S)


class ComplexS(_Returns):
    name = "complex-s"
    def spoil(self, red):
        return Reduction(red.held, red.values, red.S + 0j)


class InfoList(_Returns):
    name = "info-list"
    def spoil(self, red):
        return Reduction(red.held, red.values, red.S, info=[1, 2])
"""

EXPECTED = {
    "reset-raises": "strategy 'reset-raises' reset() raised KeyError: 'horizon' (at misbehaving.py:10)",
    "string-values": "values must be real numbers, got dtype <U",
    "integer-held": "held must be booleans, got dtype int",
    "short-values": "held and values must have shape (2,), got (2,) and (1,)",
    "complex-s": "S must be real numbers, got dtype complex128",
    "info-list": "info must be a dict, got list",
}


def test_a_plugin_whose_reset_raises_or_that_returns_bad_arrays_fails_its_run_with_a_clear_message(tmp_path):
    (tmp_path / "misbehaving.py").write_text(MISBEHAVING)
    spec = tmp_path / "sweep.toml"
    strategies = "".join(f'[[strategies]]\nname = "{name}"\n' for name in [*EXPECTED, "seed"])
    body = SWEEP.replace("broken.py", "misbehaving.py").split("[[strategies]]")[0]
    spec.write_text(
        body.replace("duration = 5.0", "duration = 0.4").replace("limits = 0.04", "limits = 0.001") + strategies
    )
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--quiet", "-j", "1"]) == 1
    runs = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    assert runs.loc["seed", "status"] == "ok"  # the sweep went on
    for name, text in EXPECTED.items():
        message = runs.loc[name, "message"]
        assert runs.loc[name, "status"] == "strategy_failed", (name, message)
        assert text in message and "\n" not in message and "Traceback" not in message, (name, message)
