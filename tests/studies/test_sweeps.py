"""Sweeps: expansion and ids, executors (local pool, Dask on loopback), interruption."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies.cli import main
from studies.parts import find_parts
from studies.runner import run_id
from studies.spec import SpecError, parse_spec
from studies.storage import BATCH_VARIABLE

Q0 = "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"


def sweep_spec(tmp_path, name="sweep", duration=5.2, extra="", head=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f'name = "{name}"\n{head}[scenario]\nduration = {duration}\nlimits = 0.04\n'
        f'trajectory = {{ kind = "arctan", speed = 3.0 }}\ninitial_state = {{ q = {Q0} }}\n'
        '[axes.product]\nlimits = [0.03, 0.05]\n"trajectory.speed" = [2.0, 3.0]\n'
        '[[strategies]]\nname = "seed"\n'
        '[[strategies]]\nname = "wls"\nparams = { form = ["redistributed"] }\n'
        '[storage]\nsignals = ["s", "u"]\nevery = 10\n' + extra
    )
    return path


def test_expansion_product_zip_and_strategy_grid():
    data = {
        "name": "x",
        "scenario": {"initial_state": {"q": [0.0] * 6}},
        "axes": {"product": {"limits": [0.02, 0.04]}, "zip": {"gains.P": [9.0, 25.0], "gains.D": [6.0, 10.0]}},
        "strategies": [{"name": "seed"}, {"name": "qp", "params": {"backend": ["osqp", "clarabel"]}}],
    }
    _, runs = parse_spec(data)
    assert len(runs) == 2 * 2 * 3
    assert {(r.gains.P, r.gains.D) for r in runs} == {(9.0, 6.0), (25.0, 10.0)}
    assert len({run_id(r) for r in runs}) == 12
    # ids are deterministic and ignore whether a default is spelled out
    _, again = parse_spec(data)
    assert [run_id(r) for r in runs] == [run_id(r) for r in again]
    spelled = dict(data, strategies=[{"name": "qp", "params": {"backend": "osqp", "regularization": 1e-6}}])
    _, one = parse_spec(
        dict(spelled, axes={"product": {"limits": [0.02]}, "zip": {"gains.P": [9.0], "gains.D": [6.0]}})
    )
    assert run_id(one[0]) == run_id(
        next(
            r
            for r in runs
            if r.limits == 0.02
            and r.gains.P == 9.0
            and r.strategy == "qp"
            and r.strategy_params.get("backend") == "osqp"
        )
    )


def test_zip_of_unequal_lengths_is_refused():
    data = {
        "name": "x",
        "scenario": {"initial_state": {"q": [0.0] * 6}},
        "axes": {"zip": {"h": [0.001], "gains.P": [1.0, 2.0]}},
    }
    with pytest.raises(SpecError, match="axes.zip"):
        parse_spec(data)


def test_bad_strategy_parameter_is_refused_at_validation(tmp_path, capsys):
    spec = sweep_spec(tmp_path, extra="")
    spec.write_text(spec.read_text().replace('form = ["redistributed"]', 'form = ["redistributed", "magic"]'))
    assert main(["validate", str(spec)]) == 2
    assert "strategy_params.form" in capsys.readouterr().err


@pytest.fixture(scope="module")
def serial_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    out = tmp / "out"
    assert main(["run", str(sweep_spec(tmp)), "--out", str(out), "-j", "1", "--quiet"]) == 0
    return pd.read_parquet(out / "runs.parquet").set_index("run_id").sort_index()


METRICS = ["s1_rms", "s2_max", "u1_peak", "u2_energy", "newton_mean"]


@pytest.mark.timeout(600)  # 1-2 min on a loaded 2-core machine
def test_local_pool_gives_the_serial_results(tmp_path, serial_runs):
    out = tmp_path / "out"
    assert main(["run", str(sweep_spec(tmp_path)), "--out", str(out), "-j", "2", "--quiet"]) == 0
    pooled = pd.read_parquet(out / "runs.parquet").set_index("run_id").sort_index()
    assert list(pooled.index) == list(serial_runs.index) and len(pooled) == 8
    pd.testing.assert_frame_equal(pooled[METRICS], serial_runs[METRICS])


@pytest.mark.timeout(600)  # 1-2 min on a loaded 2-core machine
def test_dask_local_cluster_gives_the_serial_results(tmp_path, serial_runs):
    out = tmp_path / "out"
    assert main(["run", str(sweep_spec(tmp_path)), "--out", str(out), "--executor", "dask", "-j", "2", "--quiet"]) == 0
    runs = pd.read_parquet(out / "runs.parquet").set_index("run_id").sort_index()
    pd.testing.assert_frame_equal(runs[METRICS], serial_runs[METRICS])


def test_executors_import_without_dask():
    """``studies.executors`` gives every executor; Dask is imported only when a Dask executor is made."""
    code = "import sys, studies.executors as e, studies.cli; print(e.DaskExecutor.name, 'dask' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[2],
        env={**os.environ, "PYTHONPATH": "."},
    )
    assert out.stdout.split() == ["dask", "False"]


@pytest.mark.timeout(600)  # 1-2 min on a loaded 2-core machine
def test_dask_existing_scheduler_on_loopback(tmp_path, serial_runs):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
        out = tmp_path / "out"
        args = [
            "run",
            str(sweep_spec(tmp_path)),
            "--out",
            str(out),
            "--executor",
            "dask",
            "--scheduler",
            cluster.scheduler_address,
            "--quiet",
        ]
        assert main(args) == 0
    runs = pd.read_parquet(out / "runs.parquet").set_index("run_id").sort_index()
    pd.testing.assert_frame_equal(runs[METRICS], serial_runs[METRICS])


def _children(pid):
    """Pids of the processes below ``pid`` (the fork server and the workers)."""
    out = subprocess.run(["ps", "-o", "pid=,ppid=", "-e"], capture_output=True, text=True).stdout.split()
    pairs = list(zip(map(int, out[::2]), map(int, out[1::2])))
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in pairs if p in frontier} - found
        found |= frontier
    return found


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split(")")[-1].split()[0] == "Z")  # a zombie is gone


def _finished_parts(out):
    """The runs stored under parts/ (a part file each, or several to a batch file)."""
    parts = Path(out) / "parts"
    return find_parts(parts) if parts.exists() else []


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
@pytest.mark.timeout(600)  # 2-2.5 min on a loaded 2-core machine
def test_interrupted_sweep_keeps_finished_runs_and_resume_completes(tmp_path, serial_runs, sig):
    # the Python loop: a compiled run takes ~20 ms, so the other five could all finish between
    # seeing three parts and the signal; at ~0.3 s a run the interruption always catches some in flight
    spec = sweep_spec(tmp_path, head='engine = "python"\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "studies.cli", "run", str(spec), "--out", str(out), "-j", "2", "--quiet"]
    env = {**os.environ, BATCH_VARIABLE: "0.2"}  # batches of 0.2 s: parts appear while the sweep goes on
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
    )
    deadline = time.time() + 120
    while len(_finished_parts(out)) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    workers = _children(proc.pid)
    os.killpg(proc.pid, sig)  # the whole sweep: parent and workers (as a terminal's Ctrl-C does)
    err = proc.communicate(timeout=30)[1]
    if sig == signal.SIGINT:  # one line, exit 130, the finished runs merged: `report` reads them
        assert proc.returncode == 130 and len(err.strip().splitlines()) == 1, err
        stored = pd.read_parquet(out / "runs.parquet")
        assert f"interrupted: {len(stored)} runs are stored in {out}; rerun" in err and "--resume" in err
        assert 3 <= len(stored) < 8 and (stored["status"] == "ok").all()
        assert set(pd.read_parquet(out / "timeseries.parquet")["run_id"]) == set(stored["run_id"])
        kept_ids = set(stored["run_id"])
        assert main(["report", str(out)]) == 0
        assert "are not stored (an interrupted sweep?)" in (out / "report.md").read_text()
    else:
        kept = _finished_parts(out)
        assert 3 <= len(kept) < 8
        for p in kept:  # every stored run is complete and readable: its record, its samples
            assert p.record["status"] == "ok"
            assert sum(table.num_rows for table in p.tidy()) > 0
        kept_ids = {p.run_id for p in kept}
    deadline = time.time() + 10
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)], "a worker outlived the command"
    # resume: only the missing runs are computed, the result equals an uninterrupted sweep
    log = subprocess.run([*cmd[:-1], "--resume", "--verbose"], capture_output=True, text=True, check=True).stdout
    assert log.count("skip") == len(kept_ids)
    runs = pd.read_parquet(out / "runs.parquet")
    assert (runs["engine"] == "python").all()
    resumed, serial = by_grid_point(runs), by_grid_point(serial_runs.reset_index())
    # the serial runs are compiled: trajectories equal to 1e-9, Newton counts within one at < 1 % of steps
    pd.testing.assert_frame_equal(resumed.drop(columns="newton_mean"), serial.drop(columns="newton_mean"), rtol=1e-7)
    np.testing.assert_allclose(resumed["newton_mean"], serial["newton_mean"], atol=0.01)


def by_grid_point(runs):
    """METRICS indexed by the run's parameters, not its id (an id covers the engine's kernels)."""
    key = ["limits", "trajectory.speed", "strategy", "strategy_params.form"]
    return runs.set_index(key).sort_index()[METRICS]


@pytest.mark.timeout(600)  # 1-2 min on a loaded 2-core machine
def test_rerun_of_a_changed_spec_drops_the_runs_it_no_longer_has(tmp_path):
    spec = sweep_spec(tmp_path, duration=0.5)
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--quiet"]) == 0
    assert len(pd.read_parquet(out / "runs.parquet")) == 8
    spec.write_text(spec.read_text().replace("limits = [0.03, 0.05]", "limits = [0.03]"))
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--quiet", "--resume"]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 4 and set(runs["limits"]) == {0.03}
    assert set(pd.read_parquet(out / "timeseries.parquet")["run_id"]) == set(runs["run_id"])


@pytest.mark.parametrize(
    ("signals", "stored"),
    [
        (None, {"s1", "s2", "u1", "u2", "held1", "held2"}),  # what the report draws
        ('["all"]', {"s1", "s2", "u1", "u2", "u1_cmd", "u2_cmd", "held1", "held2", "servo_cost", "newton_iterations"}
         | {f"{x}{k}" for x in "qy" for k in range(1, 7)}),
        ('["s", "u1"]', {"s1", "s2", "servo_cost", "u1", "u1_cmd"}),  # prefixes
    ],
    ids=["default", "all", "prefixes"],
)  # fmt: skip
def test_storage_signals_default_to_what_the_report_draws_and_all_stores_every_one(tmp_path, signals, stored):
    spec = sweep_spec(tmp_path, duration=0.1)
    text = spec.read_text().replace('signals = ["s", "u"]\n', "" if signals is None else f"signals = {signals}\n")
    spec.write_text(text.replace("limits = [0.03, 0.05]", "limits = [0.03]"))
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--quiet"]) == 0
    ts = pd.read_parquet(out / "timeseries.parquet")
    assert set(ts["signal"]) == stored
    assert ts.groupby("run_id")["signal"].nunique().eq(len(stored)).all() and ts["run_id"].nunique() == 4


def test_bad_row_drop_priority_is_refused_at_validation(tmp_path, capsys):
    spec = sweep_spec(tmp_path)
    spec.write_text(
        spec.read_text().replace(
            'name = "seed"\n', 'name = "row-drop"\nparams = { mode = "priority", priority = [[0, 0]] }\n', 1
        )
    )
    assert main(["validate", str(spec)]) == 2
    assert "strategy_params.priority" in capsys.readouterr().err
