"""The nearest-path-point search of :func:`studies.metrics.path_metrics`, compiled (numba).

The same mathematics as :func:`studies.metrics.nearest_on_path_reference`
(the NumPy reference it is tested against): for each late sample, the
nearest point of the reference polyline within the sample window, and of the
points within ``tie`` of it the one closest in time.  A first pass over the
window's vertices bounds the nearest distance (``d_min <= min |p - r_i|``);
a segment ``a -> b`` whose start is farther than that bound plus ``tie`` plus
its own length cannot hold a near point and is skipped, so only a few
segments per sample are evaluated exactly; blocks of segments whose bounding
sphere is farther than the bound are skipped without visiting their vertices.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Segments per block of the candidate search.
BLOCK = 32


@njit(cache=True)
def _d2(a, i, b, k):
    """Squared distance (m^2) between the points ``a[i]`` and ``b[k]`` of any dimension."""
    s = 0.0
    for c in range(a.shape[1]):
        s += (a[i, c] - b[k, c]) ** 2
    return s


@njit(cache=True)
def _segment(r, p, t, ia, ib, k):
    """Distance (m) from ``p[k]`` to segment ``r[ia] -> r[ib]`` and the path time of its nearest point."""
    dot, dd = 0.0, 0.0
    for c in range(r.shape[1]):
        d = r[ib, c] - r[ia, c]
        dot += (p[k, c] - r[ia, c]) * d
        dd += d * d
    lam = min(max(dot / max(dd, 1e-300), 0.0), 1.0)
    e2 = 0.0
    for c in range(r.shape[1]):
        e2 += (r[ia, c] + lam * (r[ib, c] - r[ia, c]) - p[k, c]) ** 2
    return np.sqrt(e2), t[ia] + lam * (t[ib] - t[ia])


@njit(cache=True)
def nearest_on_path(r, p, t, late, back, ahead, tie):
    """Contour error (m) and lag (s) of each late sample: see :func:`studies.metrics.path_metrics`.

    Parameters
    ----------
    r, p : ndarray, shape (T, d)
        Reference points and tracked points (m), planar (d = 2) or spatial (d = 3).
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
    seg = np.zeros(T)  # segment i -> i + 1: length (m)
    for i in range(T - 1):
        seg[i] = np.sqrt(_d2(r, i + 1, r, i))
    blocks = _blocks(r, seg, BLOCK)
    found = np.empty(back + ahead + 2, dtype=np.int64)
    dist, tau = np.empty(back + ahead + 4), np.empty(back + ahead + 4)
    for c in range(K):
        k = late[c]
        lo, hi = max(k - back, 0), min(k + ahead, T - 1)
        n, cand = _candidates(r, p, k, lo, hi, seg, blocks, BLOCK, tie, found)
        m = 0  # the candidates in window order: clipped copies of vertex 0, segments, copies of vertex T - 1
        for a in range(-1, n + 1):
            if a == -1 or a == n:
                if not ((k - back < 0) if a == -1 else (k + ahead > T - 1)):
                    continue
                ia = ib = 0 if a == -1 else T - 1
            else:
                ia, ib = found[a], found[a] + 1
            dist[m], tau[m] = _segment(r, p, t, ia, ib, k)
            m += 1
        best = dist[:m].min()
        gap, tau_best = np.inf, 0.0
        for a in range(m):  # the near point closest in time, the first of equals in window order
            if dist[a] <= best + tie and abs(t[k] - tau[a]) < gap:
                gap, tau_best = abs(t[k] - tau[a]), tau[a]
        contour[c], lag[c] = best, t[k] - tau_best
    return contour, lag


@njit(cache=True)
def _blocks(r, seg, B):
    """Centre vertex (index) and radius (m) of each block of ``B`` segments: every point of them lies within it."""
    T = seg.size
    nb = (T + B - 1) // B
    centre, radius = np.empty(nb, dtype=np.int64), np.zeros(nb)
    for b in range(nb):
        i0, i1 = b * B, min(b * B + B, T)  # vertices i0..i1 (the last segment ends at i1)
        c = (i0 + min(i1, T - 1)) // 2
        centre[b] = c
        for i in range(i0, min(i1 + 1, T)):
            radius[b] = max(radius[b], np.sqrt(_d2(r, i, r, c)))
    return centre, radius


@njit(cache=True)
def _candidates(r, p, k, lo, hi, seg, blocks, B, tie, found):
    """Start vertices (``found``, ascending) of the segments ``i -> i + 1``, ``lo <= i < hi``, that may be near.

    First the nearest vertex (``d_min`` is at most its distance), then the
    segments whose start is within that plus ``tie`` plus their length; in
    both passes a block of ``B`` segments whose bounding sphere lies farther
    than the bound is skipped whole.  Returns ``(count, bound)``.
    """
    centre, radius = blocks
    first, last = lo // B, (hi - 1) // B + 1
    near2 = _d2(r, k, p, k)  # vertex k is in the window
    for b in range(first, last):
        if np.sqrt(_d2(r, centre[b], p, k)) - radius[b] > np.sqrt(near2):
            continue
        for i in range(max(lo, b * B), min(hi, b * B + B)):
            near2 = min(near2, _d2(r, i, p, k))
    cand = np.sqrt(near2) + tie + 1e-12
    n = 0
    for b in range(first, last):
        if np.sqrt(_d2(r, centre[b], p, k)) - radius[b] > cand:
            continue
        for i in range(max(lo, b * B), min(hi, b * B + B)):
            if _d2(r, i, p, k) <= (cand + seg[i]) ** 2:
                found[n] = i
                n += 1
    return n, cand
