"""The nearest-path-point search of :func:`studies.metrics.path_metrics`, compiled (numba).

The same mathematics as :func:`studies.metrics.nearest_on_path_reference`
(the NumPy reference it is tested against): for each late sample, the
nearest point of the reference polyline within the sample window, and of the
points within ``tie`` of it the one closest in time.  A first pass over the
window's vertices bounds the nearest distance (``d_min <= min |p - r_i|``);
a segment ``a -> b`` whose start is farther than that bound plus ``tie`` plus
its own length cannot hold a near point and is skipped, so only a few
segments per sample are evaluated exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _segment(r, p, t, ia, ib, k):
    """Distance (m) from ``p[k]`` to segment ``r[ia] -> r[ib]`` and the path time of its nearest point."""
    ax, ay = r[ia, 0], r[ia, 1]
    dx, dy = r[ib, 0] - ax, r[ib, 1] - ay
    px, py = p[k, 0] - ax, p[k, 1] - ay
    lam = (px * dx + py * dy) / max(dx * dx + dy * dy, 1e-300)
    lam = min(max(lam, 0.0), 1.0)
    ex, ey = ax + lam * dx - p[k, 0], ay + lam * dy - p[k, 1]
    return np.sqrt(ex * ex + ey * ey), t[ia] + lam * (t[ib] - t[ia])


@njit(cache=True)
def nearest_on_path(r, p, t, late, back, ahead, tie):
    """Contour error (m) and lag (s) of each late sample: see :func:`studies.metrics.path_metrics`.

    Parameters
    ----------
    r, p : ndarray, shape (T, 2)
        Reference points and tracked points (m).
    t : ndarray, shape (T,)
    late : ndarray of int, shape (K,)
        Samples to evaluate.
    back, ahead : int
        Window in samples; indices past either end are clipped to it, as
        in the reference (zero-length segments at the end points).
    tie : float
        Distance (m) within which path points count as equally near.
    """
    T, K = t.size, late.size
    contour, lag = np.empty(K), np.empty(K)
    seg, L = np.zeros(T), np.zeros(T)  # segment i -> i + 1: length; arc length to vertex i (m)
    for i in range(T - 1):
        seg[i] = np.hypot(r[i + 1, 0] - r[i, 0], r[i + 1, 1] - r[i, 1])
        L[i + 1] = L[i] + seg[i]
    seg_max = seg.max()
    found = np.empty(back + ahead + 2, dtype=np.int64)
    for c in range(K):
        k = late[c]
        lo, hi = max(k - back, 0), min(k + ahead, T - 1)
        n, cand = _candidates(r, p, k, lo, hi, L, seg, seg_max, tie, found)
        best = np.inf
        if k - back < 0:  # clipped indices before the start: zero-length segments at vertex 0
            best = _segment(r, p, t, 0, 0, k)[0]
        for a in range(n):
            best = min(best, _segment(r, p, t, found[a], found[a] + 1, k)[0])
        if k + ahead > T - 1:
            best = min(best, _segment(r, p, t, T - 1, T - 1, k)[0])
        gap, tau_best = np.inf, 0.0
        for a in range(-1, n + 1):  # the near point closest in time, the first of equals in window order
            if a == -1 or a == n:
                edge = (k - back < 0) if a == -1 else (k + ahead > T - 1)
                if not edge:
                    continue
                ia = ib = 0 if a == -1 else T - 1
            else:
                ia, ib = found[a], found[a] + 1
            dist, tau = _segment(r, p, t, ia, ib, k)
            if dist <= best + tie and abs(t[k] - tau) < gap:
                gap, tau_best = abs(t[k] - tau), tau
        contour[c], lag[c] = best, t[k] - tau_best
    return contour, lag


@njit(cache=True)
def _candidates(r, p, k, lo, hi, L, seg, seg_max, tie, found):
    """Start vertices (in ``found``, ascending) of the segments in ``[lo, hi]`` that may hold a near point.

    ``cand`` bounds the nearest distance plus ``tie`` from above (the
    nearest vertex seen so far); a segment is kept when its start is within
    ``cand`` plus its length.  From a vertex farther than ``cand + seg_max`` by ``delta``, every
    vertex less than ``delta`` further along the path is too (a polyline's
    chord is at most its arc), so the scan jumps there by bisection on the
    arc length ``L``.  Returns ``(count, cand)``.
    """
    px, py = p[k, 0], p[k, 1]
    cand = np.hypot(r[k, 0] - px, r[k, 1] - py) + tie + 1e-12  # vertex k is in the window
    n, i = 0, lo
    while i < hi:
        d = np.hypot(r[i, 0] - px, r[i, 1] - py)
        cand = min(cand, d + tie + 1e-12)
        if d <= cand + seg[i]:
            found[n] = i
            n += 1
        delta = d - cand - seg_max
        i = i + 1 if delta <= 0 else max(i + 1, min(np.searchsorted(L, L[i] + delta), hi))
    return n, cand
