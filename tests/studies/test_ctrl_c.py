"""Ctrl-C at any stage of a study (the pool starting, the report being written): one line, no traceback."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_sweeps import _children as _descendants  # tests/studies is on the path (pytest prepends it)

ROOT = Path(__file__).resolve().parents[2]
SEED = str(ROOT / "studies" / "seed_cases.toml")


@pytest.mark.parametrize("delay", [0.3, 0.8, 1.5])
@pytest.mark.timeout(240)
def test_ctrl_c_while_the_pool_starts_ends_in_one_line_without_a_traceback(tmp_path, delay):
    # the first process below the command appears as the pool starts; within ~2 s after it the fork server
    # preloads the kernels and forks the workers, which bootstrap (before the fix, each of these delays
    # printed a traceback of the server or of a worker: KeyboardInterrupt, or a worker forked after its
    # pool was gone failing on a semaphore)
    cmd = [sys.executable, "-m", "studies.cli", "run", SEED, "--out", str(tmp_path / "out"), "-j", "2", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not _descendants(proc.pid):
        time.sleep(0.01)
    time.sleep(delay)
    assert proc.poll() is None, "the study ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted: "), err


def test_ctrl_c_while_the_report_is_written_says_the_runs_are_stored_and_how_to_write_it(tmp_path, capsys, monkeypatch):
    import studies.study as study
    from studies.cli import main

    def interrupted(root, score=None, step=None):
        step("reading the runs")
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "build_report", interrupted)
    out = tmp_path / "out"
    assert main(["run", SEED, "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err.strip()
    assert err == (
        f"interrupted: 3 runs are stored in {out}; every run is done; run `servoreduce report {out}` to write the rest"
    )
    assert main(["report", str(out)]) == 0 and (out / "report.md").is_file()


def test_the_report_has_its_own_progress_after_the_runs_bar(tmp_path, capsys):
    from studies.cli import main
    from studies.report.build import STAGES
    from studies.study import _report

    out = tmp_path / "out"
    assert main(["run", SEED, "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    _report(out, progress=True)
    err = capsys.readouterr().err
    assert "report" in err and f"{len(STAGES)}/{len(STAGES)}" in err and STAGES[-1] in err
