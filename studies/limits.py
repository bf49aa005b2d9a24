"""Time limits of a run and the user's interrupt, as the runner and the command line share them.

:func:`time_limit` ends the code inside it with :class:`RunTimeout` after a
number of seconds: by ``SIGALRM`` in a process's main thread (a pool
worker, a serial run), else by an exception raised asynchronously in the
running thread (a Dask worker thread), which acts at the next Python
bytecode.  :class:`RunTimeout` derives from ``BaseException`` so that a
plugin's ``except Exception`` cannot swallow it.
"""

from __future__ import annotations

import ctypes
import math
import signal
import threading
import time
from contextlib import contextmanager

_STATE = {"interrupted": False}


class RunTimeout(BaseException):
    """A run went past its time limit."""


def interrupted():
    """Whether the user interrupted this process (Ctrl-C): a ``KeyboardInterrupt`` is then the user's."""
    return _STATE["interrupted"]


def mark_interrupted(value=True):
    """Record that the user interrupted this process (the command line's SIGINT handler calls it)."""
    _STATE["interrupted"] = value


@contextmanager
def time_limit(seconds):
    """Raise :class:`RunTimeout` in this thread if the block runs longer than ``seconds`` (None or inf: no limit)."""
    if seconds is None or not math.isfinite(seconds):
        yield
        return
    if threading.current_thread() is threading.main_thread():
        yield from _alarm_limit(seconds)
        return
    ident = threading.get_ident()
    timer = threading.Timer(seconds, _raise_in, (ident,))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def _alarm_limit(seconds):
    """The limit of :func:`time_limit` in the main thread, by ``SIGALRM``, nested in an alarm already set.

    An alarm already set (a test's time limit, pytest-timeout's signal
    method) that comes first is left alone; one that comes later is suspended
    meanwhile and set again afterwards with the time it has left.
    """
    outer, interval = signal.getitimer(signal.ITIMER_REAL)
    if outer and outer <= seconds:
        yield
        return
    t0 = time.monotonic()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer:
            signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - t0), 1e-3), interval)


def _alarm(signum, frame):
    raise RunTimeout


def _raise_in(ident):
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(ident), ctypes.py_object(RunTimeout))


def kernels_cached():
    """Whether numba's cache holds the kernels a plain run compiles (False: the first run compiles them).

    Reads the cache index path of the compiled closed loop
    (:func:`reduction.loop.compiled.loop.run_loop`, whose index is written
    with everything it calls) and of the dense kernels the Python loop calls
    (the CTC residual and the plant step of :mod:`dynamics.compiled.kernels`).
    Kernels only some runs need (friction, encoders, a strategy's test entry
    point) compile at their first use, unannounced.  Numba internals: if they
    change, the answer is True and nothing is said.
    """
    import os

    from dynamics.compiled import index_path, kernels
    from reduction.loop.compiled.loop import run_loop

    paths = [index_path(k) for k in (run_loop, kernels.ctc_residual, kernels.plant_step)]
    return all(p is None or os.path.exists(p) for p in paths)
