"""Helpers the benchmarks share: best-of-N timing and the engines ``simulate`` offers.

``reduction.simulate`` may take ``engine="auto" | "compiled" | "python"`` (and its
result then carries ``result.engine``); :func:`engines` detects the argument,
so a benchmark times both engines where it exists and the current one otherwise.
"""

from __future__ import annotations

import inspect
import time

#: The engines timed side by side when ``simulate`` takes an ``engine`` argument.
ENGINES = ("compiled", "python")


def best(fn, repeat):
    """Smallest wall time (s) of ``repeat`` calls of ``fn()`` (the minimum is the least noisy)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def engines():
    """``ENGINES`` if ``reduction.simulate`` has an ``engine`` parameter, else ``(None,)`` (the current one)."""
    from reduction import simulate

    return ENGINES if "engine" in inspect.signature(simulate).parameters else (None,)


def engine_label(engine):
    """Column title of an engine: its name, or ``current`` without an ``engine`` argument."""
    return engine or "current"


#: Fast runs get more rounds: at least this many seconds of timed rounds (at most MAX_ROUNDS).
MIN_SECONDS, MAX_ROUNDS = 1.0, 50


def interleaved_runs(kws, engine, repeat):
    """Best wall time of each of several runs, timed in turns so slow drifts of load hit all alike.

    Parameters
    ----------
    kws : dict
        ``{name: (setup, strategy)}``: a :class:`~reduction.RunSetup` and a strategy (or None) per run.
    engine : str or None
    repeat : int
        Rounds; in each, every run once (after one warm-up round).  Rounds
        continue past ``repeat`` until they took ``MIN_SECONDS`` (up to
        ``MAX_ROUNDS``), so that runs of a few ms get as many chances at an
        undisturbed time as the longer ones.

    Returns
    -------
    dict
        ``{name: (wall, result, error)}``: the best seconds, that run's result
        and why the engine refused the run (``nan``, ``None`` and the
        exception's text), or an empty string.
    """
    from reduction import simulate

    out = {}
    eng = {} if engine is None else {"engine": engine}
    for name, (setup, strategy) in kws.items():
        try:
            out[name] = [float("inf"), simulate(setup, strategy, **eng), ""]  # warm up: compile or load the kernels
        except Exception as exc:  # a benchmark reports an engine that cannot run a case, and goes on
            out[name] = [float("nan"), None, f"{type(exc).__name__}: {exc}"]
    start, rounds = time.perf_counter(), 0
    while rounds < repeat or (time.perf_counter() - start < MIN_SECONDS and rounds < MAX_ROUNDS):
        rounds += 1
        for name, (setup, strategy) in kws.items():
            if out[name][1] is not None:
                t0 = time.perf_counter()
                res = simulate(setup, strategy, **eng)
                wall = time.perf_counter() - t0
                if wall < out[name][0]:
                    out[name][:2] = wall, res
    return {k: tuple(v) for k, v in out.items()}


def steps_of(result):
    """Closed-loop steps of a result (samples minus one)."""
    return result.t.size - 1


def fmt_us(value, width=8, digits=1):
    """``value`` µs right-aligned, ``n/a`` for NaN."""
    return f"{value:{width}.{digits}f}" if value == value else f"{'n/a':>{width}}"
