"""Ctrl-C during ``servoreduce bound``: the finished grid points are stored, one line says so, exit 130."""

import os
import signal

import pandas as pd
import pytest

import studies.bound as bound_module
from studies.bound import BOUND
from studies.cli import main

SPEC = """
name = "interrupted_bound"
[scenario]
trajectory = { kind = "arctan", width = 0.4, speed = 3.0, t_center = 1.0, x_center = 0.0, y = -0.6 }
h = 0.005
duration = 0.5
initial_state = { offset = [0.004, 0.012] }
[axes.product]
limits = [0.02, 0.03, 0.04, 0.05]
[[strategies]]
name = "seed"
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("bound_interrupt")
    (root / "spec.toml").write_text(SPEC)
    assert main(["run", str(root / "spec.toml"), "--out", str(root / "out"), "--quiet", "-j", "1"]) == 0
    return root / "out"


@pytest.fixture
def sigint_at(monkeypatch):
    """Make the n-th grid point (0-based) send this process SIGINT, as a terminal's Ctrl-C; the others a fake row."""
    previous = signal.getsignal(signal.SIGINT)

    def install(n, status="converged"):
        calls = []

        def fake(item, **kwargs):
            key, runs = item
            calls.append(key)
            if len(calls) == n + 1:
                os.kill(os.getpid(), signal.SIGINT)  # main's handler raises KeyboardInterrupt here
            row = {"grid_key": key, "ise_bound": 1.0, "ise_start": 2.0, "iterations": 1, "status": status}
            return {**row, "start_strategy": "seed", "message": "", "wall_time": 0.0, "run_ise": "{}"}

        monkeypatch.setattr(bound_module, "bound_point", fake)
        return calls

    yield install
    signal.signal(signal.SIGINT, previous)  # main leaves "a second Ctrl-C ends at once" installed


def test_ctrl_c_keeps_the_finished_grid_points_and_says_so(study, sigint_at, capsys):
    (study / BOUND).unlink(missing_ok=True)
    sigint_at(2)
    assert main(["bound", str(study), "--quiet"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"interrupted: 2 of 4 grid points finished and are stored in {study / BOUND}; "
        f"rerun `servoreduce bound {study}` to compute every grid point"
    ]
    table = pd.read_parquet(study / BOUND)
    assert len(table) == 2 and set(table["status"]) == {"converged"}
    assert not (study / ".servoreduce.lock").exists()  # the lock is released


def test_ctrl_c_keeps_the_rows_of_an_earlier_bound_it_did_not_reach(study, sigint_at, capsys):
    sigint_at(99, status="earlier")  # a whole bound first, then one interrupted at its second point
    assert main(["bound", str(study), "--quiet"]) == 0
    capsys.readouterr()
    calls = sigint_at(1, status="again")
    assert main(["bound", str(study), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "1 of 4 grid points finished" in err and "(3 more kept from an earlier bound)" in err
    table = pd.read_parquet(study / BOUND).set_index("grid_key")
    assert len(table) == 4 and table.loc[calls[0], "status"] == "again"
    assert sorted(table["status"]) == ["again", "earlier", "earlier", "earlier"]
    # in the grid points' order
    assert list(table.index) == [key for key, _ in bound_module.grid_points(*_runs_and_scenarios(study))]


def _runs_and_scenarios(study):
    return pd.read_parquet(study / "runs.parquet"), bound_module.study_scenarios(study)[1]
