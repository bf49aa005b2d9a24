"""Plugins that exit, interrupt, kill their worker or never return: each is its run's status, the sweep goes on."""

import logging

import pandas as pd
import pytest

from studies.cli import main

HOSTILE = """
import os, sys, time
from reduction import ReductionStrategy

class _Base(ReductionStrategy):
    def reduce(self, task):
        if task.t > 0.1:
            self.misbehave()
        held, values = task.clamped()
        return self.keep_rows(task, held, values)

    def keep_rows(self, task, held, values):
        from reduction import Reduction
        return Reduction.keep_rows(held, values, task.priority[: int((~held).sum())], task.l)

class Exits(_Base):
    name = "exits"
    def misbehave(self):
        sys.exit(3)

class Interrupts(_Base):
    name = "interrupts"
    def misbehave(self):
        raise KeyboardInterrupt

class KillsItsWorker(_Base):
    name = "kills"
    def misbehave(self):
        os._exit(7)

class Sleeps(_Base):
    name = "sleeps"
    def misbehave(self):
        time.sleep(1000)

class Spins(_Base):
    name = "spins"
    def misbehave(self):
        while True:
            try:
                pass
            except Exception:  # swallows what it can: the time limit is not an Exception
                pass
"""

SWEEP = """
name = "hostile"
plugins = ["hostile.py"]
[scenario]
trajectory = {{ kind = "arctan", speed = 3.0 }}
limits = 0.001
duration = 0.4
initial_state = {{ q = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588] }}
[resources]
timeout = {timeout}
{strategies}
"""


def _sweep(tmp_path, names, timeout=4.0):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    spec = tmp_path / "hostile.toml"
    spec.write_text(SWEEP.format(timeout=timeout, strategies="".join(f'[[strategies]]\nname = "{n}"\n' for n in names)))
    return spec


def test_every_kind_of_plugin_failure_is_a_status_in_a_two_worker_sweep(tmp_path, capsys, warm_kernels):
    names = ["seed", "exits", "interrupts", "kills", "sleeps", "spins", "none"]
    out = tmp_path / "out"
    assert main(["run", str(_sweep(tmp_path, names)), "--out", str(out), "-j", "2", "--quiet"]) == 1
    runs = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    status = runs["status"].to_dict()
    assert status == {
        "seed": "ok",
        "none": "ok",
        "exits": "error",
        "interrupts": "error",
        "kills": "worker_died",
        "sleeps": "timeout",
        "spins": "timeout",
    }
    assert "SystemExit(3)" in runs.loc["exits", "message"]
    assert "KeyboardInterrupt" in runs.loc["interrupts", "message"]
    assert "time limit of 4 s" in runs.loc["sleeps", "message"]
    assert "worker process running this run died" in runs.loc["kills", "message"]
    assert "7 runs, 5 failed" in capsys.readouterr().out


@pytest.fixture(scope="module")
def warm_kernels(tmp_path_factory):
    """A seed run without time limit first: in a fresh clone the first run in a process compiles the kernels."""
    tmp = tmp_path_factory.mktemp("warm")
    assert (
        main(["run", str(_sweep(tmp, ["seed"])), "--out", str(tmp / "o"), "-j", "1", "--quiet", "--timeout", "inf"])
        == 0
    )


def test_in_one_process_the_time_limit_and_exits_act_too(tmp_path, warm_kernels):
    out = tmp_path / "out"
    spec = _sweep(tmp_path, ["exits", "spins", "seed"], timeout=2.0)
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--quiet", "--timeout", "1.5"]) == 1
    runs = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    assert runs["status"].to_dict() == {"exits": "error", "spins": "timeout", "seed": "ok"}
    assert "1.5 s" in runs.loc["spins", "message"]


def test_retry_failed_reruns_only_the_failed_runs(tmp_path, capsys, warm_kernels):
    out = tmp_path / "out"
    spec = _sweep(tmp_path, ["exits", "seed"])
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--quiet"]) == 1
    first = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--resume", "--verbose"]) == 1
    assert capsys.readouterr().out.count("skip") == 2  # --resume alone keeps the failed run as it is
    assert main(["run", str(spec), "--out", str(out), "-j", "1", "--resume", "--retry-failed", "--verbose"]) == 1
    log = capsys.readouterr().out
    assert log.count("skip") == 1 and "skip seed" in log and "exits" in log
    again = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    assert len(again) == 2 and again.loc["seed", "wall_time"] == first.loc["seed", "wall_time"]


NAMED_LIKE_SEED = """
from reduction import ReductionStrategy
from reduction.seed import SeedClampPriority

class MySeed(SeedClampPriority):
    name = "seed"
"""


@pytest.mark.parametrize("override", [False, True])
def test_a_plugin_named_like_a_built_in_is_refused_unless_the_spec_overrides(tmp_path, capsys, override):
    (tmp_path / "myseed.py").write_text(NAMED_LIKE_SEED)
    spec = tmp_path / "s.toml"
    spec.write_text(
        SWEEP.format(timeout=60, strategies='[[strategies]]\nname = "seed"\n').replace("hostile.py", "myseed.py")
        + ('override_builtins = ["seed"]\n' if override else "")
    )
    text = spec.read_text()
    if override:  # a top-level key must come before the tables
        text = 'override_builtins = ["seed"]\n' + text.replace('override_builtins = ["seed"]\n', "")
        spec.write_text(text)
    code = main(["validate", str(spec)])
    err = capsys.readouterr().err
    if override:
        assert code == 0
    else:
        assert code == 2 and "defines strategy 'seed', the name of a built-in" in err and "override_builtins" in err


BAD_CLASSES = {
    "constructor": 'class P(ReductionStrategy):\n    name = "p"\n    def __init__(self, **kw):\n'
    '        raise ValueError("no")\n    def reduce(self, task):\n        pass\n',
    "parameters": 'class P(ReductionStrategy):\n    name = "p"\n    parameters = ["gain"]\n'
    "    def reduce(self, task):\n        pass\n",
}


@pytest.mark.parametrize("kind", sorted(BAD_CLASSES))
def test_a_plugin_class_that_cannot_be_made_is_refused_in_one_line(tmp_path, capsys, kind):
    (tmp_path / "p.py").write_text("from reduction import ReductionStrategy\n" + BAD_CLASSES[kind])
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP.format(timeout=60, strategies='[[strategies]]\nname = "p"\n').replace("hostile.py", "p.py"))
    assert main(["validate", str(spec)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and {"constructor": "ValueError: no", "parameters": "must be dicts"}[kind] in err


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("studies.dask_executor.SCHEDULER_TIMEOUT", "1s")
    spec = _sweep(tmp_path, ["seed"])
    args = ["run", str(spec), "--out", str(tmp_path / "o"), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"]
    assert main([*args, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --scheduler tcp://127.0.0.1:9: no Dask scheduler answers there") and "\n" not in err


DOOMS = """
import os, signal, time
from pathlib import Path
from distributed import get_client
from reduction import Reduction, ReductionStrategy
from studies.parts import find_parts

def keep_rows(task):
    held, values = task.clamped()
    return Reduction.keep_rows(held, values, task.priority[: int((~held).sum())], task.l)

class KillsEveryWorker(ReductionStrategy):
    \"\"\"Once the other runs are stored, kills every worker of the cluster; none restarts (the doom mark).\"\"\"
    name = "dooms"
    def reduce(self, task):
        if task.t > 0.1:
            deadline = time.monotonic() + 40  # within its time limit
            while len(find_parts(Path({out!r}) / "parts")) < 2 and time.monotonic() < deadline:
                time.sleep(0.1)
            Path({doom!r}).touch()
            pids = get_client().run(os.getpid)
            for pid in sorted(pids.values(), key=lambda pid: pid == os.getpid()):  # its own worker last
                os.kill(pid, signal.SIGKILL)
        return keep_rows(task)

class Naps(ReductionStrategy):
    name = "naps"
    def reduce(self, task):
        if task.t > 0.1:
            time.sleep(1000)
        return keep_rows(task)

class Dozes(Naps):
    name = "dozes"
"""


@pytest.mark.timeout(600)  # 2 min on a loaded 2-core machine, kernels warmed included
def test_a_dask_cluster_that_loses_every_worker_ends_the_run_with_the_finished_runs_stored(
    tmp_path, capsys, caplog, monkeypatch, warm_kernels
):
    import dask
    from dask.distributed import LocalCluster

    from studies.dask_executor import CLUSTER_CONFIG

    doom, out = tmp_path / "doom", tmp_path / "o"
    (tmp_path / "die_if_doomed.py").write_text(f"import os\nif os.path.exists({str(doom)!r}):\n    os._exit(4)\n")
    spec = _sweep(tmp_path, ["seed", "none", "dooms", "naps", "dozes"], timeout=60.0)
    (tmp_path / "hostile.py").write_text(DOOMS.format(doom=str(doom), out=str(out)))
    spec.write_text(spec.read_text() + "[bound]\nenabled = true\n")  # not computed: no worker is left
    monkeypatch.setattr("studies.dask_executor.WORKER_WAIT", 5.0)
    preload = [str(tmp_path / "die_if_doomed.py")]  # imported by each worker as it starts: none lives after the doom
    with dask.config.set(CLUSTER_CONFIG):
        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, preload=preload
        )
    try:
        args = ["run", str(spec), "--out", str(out), "--executor", "dask", "--scheduler", cluster.scheduler_address]
        with caplog.at_level(logging.WARNING, logger="studies"):
            assert main([*args, "--quiet"]) == 1
    finally:
        cluster.close(timeout=30)
    runs = pd.read_parquet(out / "runs.parquet").set_index("strategy")
    died = {"dooms": "worker_died", "naps": "worker_died", "dozes": "worker_died"}
    assert runs["status"].to_dict() == {"seed": "ok", "none": "ok", **died}  # the finished runs are kept
    lost = runs["message"].str.contains("the Dask cluster has lost all its workers: none came back within 5 s")
    assert lost.sum() >= 1  # in flight: its worker died; queued: no worker was left to run it
    assert "5 runs, 3 failed" in capsys.readouterr().out
    lines = [r.getMessage() for r in caplog.records]
    assert sum(f"the sweep ends, {lost.sum()} unfinished runs are recorded as worker_died" in m for m in lines) == 1
    assert any(m.startswith("warning: no bound computed") for m in lines) and not (out / "bound.parquet").exists()
    assert (out / "manifest.json").is_file()
