"""Fixtures of the report tests: studies run into temporary folders (the tests never read results/)."""

import re
from pathlib import Path

import pytest

from studies.cli import main

ROOT = Path(__file__).resolve().parents[2]
Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"

# A strategy like `seed` that raises after 4.8 s whenever the limit is under 0.035 N m:
# its runs at the tight limit fail midway (status strategy_failed, time series kept up to there).
FRAGILE = """
from reduction import Reduction, ReductionStrategy


class Fragile(ReductionStrategy):
    name = "fragile"

    def reduce(self, task):
        if task.t > 4.8 and task.upper.min() < 0.035:
            raise RuntimeError("gave up at a tight limit")
        held, values = task.clamped()
        return Reduction.keep_rows(held, values, task.priority[: int((~held).sum())], task.l)
"""

SMALL = f"""
name = "small"
description = "A small sweep for the report tests"
plugins = ["fragile.py"]
[scenario]
duration = 5.6
h = 0.005
limits = 0.04
priority = [0, 1]
trajectory = {{ kind = "arctan", speed = 3.0 }}
initial_state = {{ q = {Q0} }}
[axes.product]
limits = [0.03, 0.05]
"trajectory.speed" = [2.0, 3.0]
[[strategies]]
name = "none"
[[strategies]]
name = "seed"
[[strategies]]
name = "wls"
params = {{ form = ["redistributed"] }}
[[strategies]]
name = "fragile"
[storage]
signals = ["s", "u", "held"]
every = 10
"""


@pytest.fixture(scope="session")
def seed_study(tmp_path_factory):
    """The bundled seed study run into a temporary folder (the tests never read results/)."""
    out = tmp_path_factory.mktemp("seed") / "seed_cases"
    assert main(["run", str(ROOT / "studies" / "seed_cases.toml"), "--out", str(out), "--quiet"]) == 0
    return out


VARIANTS_SPEC = (ROOT / "studies" / "strategies.toml").read_text()


@pytest.fixture(scope="session")
def variants_study(tmp_path_factory):
    """Every variant of the bundled strategies study at one grid point, for 0.3 s."""
    tmp = tmp_path_factory.mktemp("variants")
    text = re.sub(r"\[axes\.product\].*?\n\n", "", VARIANTS_SPEC, flags=re.S).replace(
        "duration = 10.0", "duration = 0.3"
    )
    (tmp / "strategies.toml").write_text(text)
    out = tmp / "out"
    assert main(["run", str(tmp / "strategies.toml"), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def small(tmp_path_factory):
    """A stored 16-run study (4 variants x 2 limits x 2 speeds; 2 runs fail), its report written by `run`."""
    tmp = tmp_path_factory.mktemp("small")
    (tmp / "fragile.py").write_text(FRAGILE)
    (tmp / "small.toml").write_text(SMALL)
    out = tmp / "out"
    assert main(["run", str(tmp / "small.toml"), "--out", str(out), "-j", "2", "--quiet"]) == 1  # some runs failed
    return out
