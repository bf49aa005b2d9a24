"""Every test has a time limit (pytest-timeout, set in ``pyproject.toml``): a hang fails with its stack.

The signal method's alarm and the runs' own (:func:`studies.limits.time_limit`) share ``SIGALRM``: a run's
limit must leave the test's alarm running.
"""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

HANGS = """
import threading


def test_waits_for_ever():
    threading.Event().wait()
"""


def test_the_default_limit_and_method_come_from_pyproject(pytestconfig):
    assert float(pytestconfig.getini("timeout")) >= 60
    assert pytestconfig.getini("timeout_method") == "signal"


def test_a_hanging_test_fails_with_the_stack_of_its_wait_under_xdist(tmp_path):
    (tmp_path / "test_hangs.py").write_text(HANGS)
    cmd = [sys.executable, "-m", "pytest", "-c", str(ROOT / "pyproject.toml"), "--rootdir", str(tmp_path), "-n", "1"]
    cmd += ["-p", "no:randomly", "-p", "no:cacheprovider", "-o", "timeout=2", str(tmp_path / "test_hangs.py")]
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert time.monotonic() - t0 < 60
    assert done.returncode == 1  # one test failed (not a crashed worker, not an error of the session)
    text = done.stdout + done.stderr
    assert "Timeout" in text and "threading.Event().wait()" in text and "1 failed" in text


@pytest.fixture
def test_alarm():
    """The time left of this test's alarm (pytest-timeout's signal method sets one)."""
    left, _ = signal.getitimer(signal.ITIMER_REAL)
    if not left:
        pytest.skip("no alarm: pytest-timeout is off or uses its thread method")
    return left


def test_a_run_time_limit_inside_a_test_leaves_the_test_alarm_running(test_alarm):
    from studies.limits import RunTimeout, time_limit

    with pytest.raises(RunTimeout), time_limit(0.2):
        while True:
            pass
    left, _ = signal.getitimer(signal.ITIMER_REAL)
    assert test_alarm - 5 < left < test_alarm  # set again, with what it had left


def test_a_run_time_limit_longer_than_the_test_alarm_leaves_it_alone(test_alarm):
    from studies.limits import _alarm, time_limit

    handler = signal.getsignal(signal.SIGALRM)
    with time_limit(test_alarm + 100):
        assert signal.getsignal(signal.SIGALRM) is handler is not _alarm
        assert 0 < signal.getitimer(signal.ITIMER_REAL)[0] <= test_alarm
    assert signal.getitimer(signal.ITIMER_REAL)[0] > 0
