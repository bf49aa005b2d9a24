"""The results folder's lock across hosts: host, pid and heartbeat; a live one refused, a stale one taken over."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import studies.lock as lock
from studies.cli import main
from studies.lock import LOCK, STALE_SECONDS, folder_lock, read_lock

ROOT = Path(__file__).resolve().parents[2]
SEED = str(ROOT / "studies" / "seed_cases.toml")


def _write_lock(folder, host, pid, age):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / LOCK).write_text(json.dumps({"host": host, "pid": pid, "heartbeat": time.time() - age}))


def test_the_lock_records_host_pid_and_a_heartbeat_that_is_renewed(tmp_path, monkeypatch):
    monkeypatch.setenv(lock.HOST_VARIABLE, "host-a")
    monkeypatch.setattr(lock, "HEARTBEAT_SECONDS", 0.05)
    with folder_lock(tmp_path):
        first = read_lock(tmp_path / LOCK)
        assert first["host"] == "host-a" and first["pid"] == os.getpid() and abs(first["heartbeat"] - time.time()) < 5
        deadline = time.time() + 10
        while read_lock(tmp_path / LOCK)["heartbeat"] == first["heartbeat"] and time.time() < deadline:
            time.sleep(0.02)
        assert read_lock(tmp_path / LOCK)["heartbeat"] > first["heartbeat"]
    assert not (tmp_path / LOCK).exists() and list(tmp_path.iterdir()) == []  # no temporary file left


def test_a_fresh_lock_of_another_host_is_refused_naming_host_and_pid(tmp_path, capsys):
    _write_lock(tmp_path, "node17.cluster", 4242, age=STALE_SECONDS / 2)
    assert main(["bound", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "another servoreduce command (host node17.cluster, pid 4242) is writing this folder" in err
    assert "\n" not in err
    assert read_lock(tmp_path / LOCK)["host"] == "node17.cluster"  # left as it was


def test_a_stale_lock_of_another_host_is_taken_over_with_a_warning(tmp_path, capsys):
    _write_lock(tmp_path, "node17.cluster", 4242, age=STALE_SECONDS + 60)
    assert main(["bound", str(tmp_path)]) == 2  # taken over, then the folder has no study: the command says so
    out, err = capsys.readouterr()
    assert "the lock of host node17.cluster, pid 4242 has not been renewed for" in out and "taken over" in out
    assert "expected runs.parquet and manifest.json" in err
    assert not (tmp_path / LOCK).exists()  # released at the end


def test_a_lock_of_another_host_with_the_pid_of_a_live_process_here_is_judged_by_its_heartbeat(tmp_path):
    _write_lock(tmp_path, "node17.cluster", os.getpid(), age=STALE_SECONDS + 60)  # a pid of here means nothing
    with folder_lock(tmp_path):
        assert read_lock(tmp_path / LOCK)["host"] == lock.host_id()


def test_a_takeover_judged_on_a_stale_lock_never_removes_the_lock_another_command_took_meanwhile(tmp_path):
    _write_lock(tmp_path, "node17.cluster", 4242, age=STALE_SECONDS + 60)
    stale = read_lock(tmp_path / LOCK)  # what both commands read and judged stale
    lock.remove_stale(tmp_path / LOCK, stale)  # the first removes it
    _write_lock(tmp_path, "node18.cluster", 777, age=0)  # and creates its own lock
    lock.remove_stale(tmp_path / LOCK, stale)  # the second, late: must leave the new owner's lock
    assert read_lock(tmp_path / LOCK)["host"] == "node18.cluster"
    with pytest.raises(lock.FolderBusy, match="host node18.cluster, pid 777"):
        with folder_lock(tmp_path):
            pass
    assert not (tmp_path / (LOCK + ".takeover")).exists()


def test_a_takeover_guard_left_by_a_crashed_command_is_removed_once_old(tmp_path, monkeypatch):
    _write_lock(tmp_path, "node17.cluster", 4242, age=STALE_SECONDS + 60)
    guard = tmp_path / (LOCK + ".takeover")
    guard.touch()
    monkeypatch.setattr(lock, "GUARD_WAIT_SECONDS", 0.2)
    with pytest.raises(lock.FolderBusy):  # a fresh guard: another takeover is under way, this one gives up
        with folder_lock(tmp_path):
            pass
    old = time.time() - lock.GUARD_STALE_SECONDS - 10
    os.utime(guard, (old, old))
    with folder_lock(tmp_path):  # an old guard: its command died; the stale lock is taken over
        assert read_lock(tmp_path / LOCK)["pid"] == os.getpid()
    assert not guard.exists()


@pytest.mark.parametrize("content", ["", "garbage", "[1, 2]", '{"pid": "x"}'])
def test_an_unreadable_lock_is_taken_over(tmp_path, content):
    (tmp_path / LOCK).write_text(content)
    with folder_lock(tmp_path):
        assert read_lock(tmp_path / LOCK)["pid"] == os.getpid()


def test_two_runs_on_two_hosts_on_one_folder_one_is_refused(tmp_path, capsys, monkeypatch):
    spec = tmp_path / "long.toml"
    spec.write_text(Path(SEED).read_text().replace("duration = 10.0", "duration = 600.0"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "studies.cli", "run", str(spec), "--out", str(out), "-j", "1", "--quiet"]
    env = {**os.environ, lock.HOST_VARIABLE: "host-a"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while read_lock(out / LOCK) is None and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert read_lock(out / LOCK) == {**read_lock(out / LOCK), "host": "host-a", "pid": proc.pid}
        monkeypatch.setenv(lock.HOST_VARIABLE, "host-b")
        assert main(["run", str(spec), "--out", str(out), "--quiet", "--resume"]) == 2
        err = capsys.readouterr().err
        assert f"another servoreduce command (host host-a, pid {proc.pid}) is writing this folder" in err
        assert proc.poll() is None  # the first goes on
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert not (out / LOCK).exists()  # the first released it when it stopped
