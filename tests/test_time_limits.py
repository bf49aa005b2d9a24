"""Every test has a time limit (pytest-timeout, set in ``pyproject.toml``): a hang fails with the stacks."""

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HANGS = """
import threading


def test_waits_for_ever():
    threading.Event().wait()
"""


def test_the_default_limit_and_method_come_from_pyproject(pytestconfig):
    assert float(pytestconfig.getini("timeout")) >= 60
    assert pytestconfig.getini("timeout_method") == "thread"  # the runs' own limit uses SIGALRM


def test_a_hanging_test_fails_with_the_stack_of_its_wait(tmp_path):
    (tmp_path / "test_hangs.py").write_text(HANGS)
    cmd = [sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"), "--rootdir", str(tmp_path)]
    cmd += ["-p", "no:randomly", "-p", "no:cacheprovider", "-o", "timeout=2", str(tmp_path / "test_hangs.py")]
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert time.monotonic() - t0 < 60
    assert done.returncode != 0
    text = done.stdout + done.stderr
    assert "Timeout" in text and "test_waits_for_ever" in text and "threading.Event().wait()" in text
