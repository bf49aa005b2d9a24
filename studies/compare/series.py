"""Time histories shrunk for the explorer's drill-down: ``||s||`` and each ``u_j`` of every run, a few bytes each.

Each run's samples are cut into at most :data:`POINTS` bins of consecutive
samples; a bin keeps its sample of largest magnitude (so peaks survive), and
the run is drawn with the bins evenly spread from its first to its last
sample time.  The kept values of one signal of one run are quantised to 256
levels between their minimum and maximum and stored as base64 text: about
``POINTS * 4 / 3`` characters per signal.  Everything is vectorised over the
whole ``timeseries.parquet``: no loop over the rows.
"""

from __future__ import annotations

import base64
import re

import numpy as np
import pandas as pd

#: Most points of one run's drawn signal.
POINTS = 96
#: Quantisation levels of a stored point.
LEVELS = 255


def _sorted(run, t, value):
    """Rows sorted by run, then time: ``(run, t, value)`` as arrays."""
    order = np.lexsort((t, run))
    return run[order], t[order], value[order]


def _sum_by_sample(run, t, value):
    """Sum of ``value`` over rows sharing ``(run, t)`` (the servo rows at one sample), sorted by run and time."""
    run, t, value = _sorted(run, t, value)
    if run.size == 0:
        return run, t, value
    new = np.r_[True, (run[1:] != run[:-1]) | (t[1:] != t[:-1])]
    starts = np.flatnonzero(new)
    return run[starts], t[starts], np.add.reduceat(value, starts)


def decimate(run, t, value, n_runs, points=POINTS):
    """Per run, at most ``points`` bins of consecutive samples, each keeping its largest-magnitude sample.

    Parameters
    ----------
    run : numpy.ndarray of int, shape (n,)
        Run code of each sample (0 to ``n_runs - 1``), sorted with ``t``.
    t : numpy.ndarray, shape (n,)
        Sample time (s), increasing within a run.
    value : numpy.ndarray, shape (n,)
        The signal (non-finite values count as 0).
    n_runs : int
    points : int

    Returns
    -------
    counts : numpy.ndarray of int, shape (n_runs,)
        Points kept per run (0 for a run without samples).
    kept : numpy.ndarray, shape (counts.sum(),)
        The kept values, run by run, in time order.
    span : numpy.ndarray, shape (n_runs, 2)
        First and last sample time of each run (NaN without samples).
    """
    value = np.where(np.isfinite(value), value, 0.0)
    n = np.bincount(run, minlength=n_runs)  # samples per run
    start = np.r_[0, np.cumsum(n)[:-1]]
    pos = np.arange(run.size) - start[run]
    m = np.minimum(n, points)
    bins = pos * m[run] // np.maximum(n[run], 1)
    key = run.astype(np.int64) * points + bins  # sorted: runs in order, bins in order within each
    if key.size:
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])  # (n_kept,) first sample of each bin
        size = np.diff(np.r_[starts, key.size])
        magnitude = np.abs(value)
        peak = np.repeat(np.maximum.reduceat(magnitude, starts), size)
        hit = np.flatnonzero(magnitude == peak)  # samples at their bin's largest magnitude
        bin_of = np.repeat(np.arange(starts.size), size)[hit]
        kept = value[hit[np.r_[True, bin_of[1:] != bin_of[:-1]]]]  # the first of them in each bin
    else:
        kept = np.zeros(0)
    span = np.full((n_runs, 2), np.nan)
    has = n > 0
    span[has, 0] = t[start[has]]
    span[has, 1] = t[start[has] + n[has] - 1]
    return m, kept, span


def _encoded(counts, kept):
    """Per run ``[lo, hi, base64]`` of its kept values quantised between their min and max (None: no points)."""
    has = counts > 0
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    lo = np.full(counts.size, np.nan)
    hi = np.full(counts.size, np.nan)
    if kept.size:
        lo[has] = np.minimum.reduceat(kept, starts[has])
        hi[has] = np.maximum.reduceat(kept, starts[has])
    lo_k, hi_k = np.repeat(lo, counts), np.repeat(hi, counts)  # (n_kept,)
    span = np.where(hi_k > lo_k, hi_k - lo_k, 1.0)
    q = np.rint((kept - lo_k) * (LEVELS / span)).astype(np.uint8).tobytes()
    out = []
    for k, (c, start) in enumerate(zip(counts.tolist(), starts.tolist())):
        out.append(None if c == 0 else [float(lo[k]), float(hi[k]), base64.b64encode(q[start : start + c]).decode()])
    return out


def _codes(column, ids):
    """Position of each row's value in ``ids`` (-1: not there), hashing each distinct value once."""
    codes, uniques = pd.factorize(column)
    where = ids.get_indexer(pd.Index(uniques).astype(str))
    return np.where(codes >= 0, where[codes], -1)


def run_series(timeseries, run_ids, points=POINTS):
    """The drill-down signals of ``run_ids`` from a tidy time-series table.

    Parameters
    ----------
    timeseries : pandas.DataFrame
        Columns ``run_id``, ``t`` (s), ``signal`` (``s1`` m, ``u1`` N m, ...)
        and ``value``, as ``timeseries.parquet`` stores them.
    run_ids : sequence of str
    points : int

    Returns
    -------
    list
        One entry per id: None where nothing is stored, else
        ``{"t": [t_first, t_last], "signals": [[name, unit, lo, hi, base64], ...]}``
        with ``‖s‖`` (mm, the Euclidean norm over the servo rows) first,
        then ``u1``, ``u2`` ... (N m).
    """
    ids = pd.Index(list(run_ids))
    out = [None] * len(ids)
    if timeseries is None or timeseries.empty or not len(ids):
        return out
    code = _codes(timeseries["run_id"], ids)
    mine = code >= 0
    run, t = code[mine], timeseries["t"].to_numpy(dtype=float)[mine]
    value = timeseries["value"].to_numpy(dtype=float)[mine]
    sig_codes, names = pd.factorize(timeseries["signal"])
    sig_codes, names = sig_codes[mine], [str(n) for n in names]
    servo = np.isin(sig_codes, [k for k, s in enumerate(names) if re.fullmatch(r"s\d+", s)])
    inputs = sorted((s for s in names if re.fullmatch(r"u\d+", s)), key=lambda s: int(s[1:]))
    parts = []
    if servo.any():
        r, tt, sq = _sum_by_sample(run[servo], t[servo], value[servo] ** 2)
        parts.append(("‖s‖", "mm", r, tt, 1e3 * np.sqrt(sq)))
    for u in inputs:
        sel = sig_codes == names.index(u)
        parts.append((u, "N m", *_sorted(run[sel], t[sel], value[sel])))
    for name, unit, r, tt, v in parts:
        counts, kept, span = decimate(r, tt, v, len(ids), points)
        for k, enc in enumerate(_encoded(counts, kept)):
            if enc is None:
                continue
            if out[k] is None:
                out[k] = {"t": [float(span[k, 0]), float(span[k, 1])], "signals": []}
            out[k]["signals"].append([name, unit, *enc])
    return out
