"""Saturation in stored time series: when an actuator is at its limit, when an input is held, the zoom window, lanes.

The time-history figure (:mod:`studies.report.time_histories`) draws its
curves from a :class:`Trace` per run; this module finds, from the samples
alone, the intervals it marks: an actuator *at its limit* (``|u_j| = U_j``,
what the comparison tables count) and an input *held by the strategy* (the
stored ``held{j}`` flag, which a strategy such as ``mpc`` may set inside the
box), the *saturation window* the right-hand column zooms on, and the lanes
panel drawing both kinds of interval, one lane per (run, actuator).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

#: Relative tolerance of "at the limit" (as :func:`studies.metrics.run_metrics`).
AT_LIMIT = 1e-9
#: The zoom window is the main saturation episode padded by this share of its length on both sides ...
ZOOM_PAD = 0.15
#: ... and by at least this much (s).
ZOOM_MIN_PAD = 0.1
#: Intervals further apart than this share of the run's span are separate episodes; the zoom shows the main one.
ZOOM_GAP = 0.1
#: Two runs whose drawn signals differ by at most this share of the signal's range are drawn once: far below a
#: pixel (1e-3 of a panel), above a QP solver's tolerance (wls and qp agree to 1.1e-9 of the torque's range).
SAME_RUN = 1e-6
#: Lane geometry (lane ``i`` spans ``i - 0.5 .. i + 0.5``, drawn top to bottom): at-limit bar, held bar.
AT_LIMIT_BAR = (-0.4, 0.52)  # (offset of the top edge, height)
HELD_BAR = (0.2, 0.2)
#: Colour of the held bars (and of the legend's patch).
HELD_COLOUR = "k"


def json_or_value(v):
    """A JSON-encoded list (as ``runs.parquet`` stores lists) decoded, anything else as is."""
    return json.loads(v) if isinstance(v, str) else v


def limit_of(limits, j):
    """Limit (N m) of actuator ``j`` (0-based) from a stored ``limits`` value (number or list)."""
    arr = np.atleast_1d(np.asarray(json_or_value(limits), dtype=float))
    return float(arr[j] if arr.size > 1 else arr[0])


def saturation_mask(u, limit, held=None):
    """Samples where an actuator is at its limit.

    Parameters
    ----------
    u : array_like, shape (n,)
        Applied torque samples (N m); NaN (no torque applied) is never saturated.
    limit : float
        The actuator's bound ``U`` (N m); ``inf`` for none.
    held : array_like, shape (n,), or None
        The ``held`` flags of the same samples (1 where the strategy held the input).

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
        ``|u| >= U (1 - 1e-9)`` or ``held``.
    """
    u = np.asarray(u, dtype=float)
    with np.errstate(invalid="ignore"):
        mask = np.abs(u) >= limit * (1 - AT_LIMIT) if np.isfinite(limit) else np.zeros(u.shape, bool)
    if held is not None:
        mask = mask | (np.nan_to_num(np.asarray(held, dtype=float)) > 0.5)
    return mask


def saturation_intervals(t, mask):
    """Time intervals covered by consecutive flagged samples.

    The torque of sample ``t_k`` is held until the next sample, so a flagged
    run of samples ``k..m`` covers ``[t_k, t_{m+1}]`` (the last sample covers
    one median sample spacing).

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times (s).
    mask : array_like of bool, shape (n,)
        Flags of the samples.

    Returns
    -------
    list of (float, float)
        Start and end times (s) of each interval.
    """
    t = np.asarray(t, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    ends = np.append(t[1:], t[-1] + dt)
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(ends[b])) for a, b in zip(starts, stops)]


# ----------------------------------------------------------------------------- one run


@dataclass
class Trace:
    """One run's samples as the figure draws them.

    ``t`` has shape (n,) (s); ``signals`` maps ``s1, s2, ...`` (m) and
    ``u1, u2, ...`` (N m) to arrays of shape (n,); ``limits[j - 1]`` is
    ``U_j`` (N m, ``inf`` for none); ``at_limit[j]`` and ``held[j]`` are the
    intervals (s) where actuator ``j`` is at its limit and where the strategy
    held input ``j`` (``held`` has no key ``j`` when the run stored no
    ``held{j}`` signal).
    """

    run_id: str
    variant: str
    name: str  # what its lanes say: the variant, with the run's label when the block has several of the variant
    status: str
    t: np.ndarray
    signals: dict
    limits: tuple
    at_limit: dict = field(default_factory=dict)
    held: dict = field(default_factory=dict)
    same: tuple = ()  # the variants of the runs drawn identically, drawn by this trace too (see merge_identical)

    @property
    def label(self):
        """The legend's text: the variant, and those of the identical runs it stands for (``wls = qp``)."""
        return " = ".join((self.variant, *self.same))

    @property
    def ok(self):
        return self.status == "ok"

    @property
    def actuators(self):
        """Actuator numbers ``j`` (1-based) with a stored ``u{j}``."""
        return sorted(int(k[1:]) for k in self.signals if k.startswith("u"))


def _indexed(columns, prefix):
    """Names ``prefix1, prefix2, ...`` among ``columns``, in index order."""
    names = [c for c in columns if c.startswith(prefix) and c[len(prefix) :].isdigit()]
    return sorted(names, key=lambda c: int(c[len(prefix) :]))


def make_trace(run, wide, name=None):
    """The :class:`Trace` of one run.

    Parameters
    ----------
    run : mapping
        Its ``runs`` row: ``run_id``, ``variant``, ``limits`` and, if present, ``status``.
    wide : pandas.DataFrame
        Its samples: index ``t`` (s, increasing), columns ``s{j}`` (m), ``u{j}`` (N m), ``held{j}`` (0/1).
    name : str or None
        What its lanes say (default: the variant).
    """
    t = wide.index.to_numpy(dtype=float)
    signals = {c: wide[c].to_numpy(dtype=float) for c in _indexed(wide.columns, "s") + _indexed(wide.columns, "u")}
    u_cols = _indexed(wide.columns, "u")
    limits = tuple(limit_of(run["limits"], j) for j in range(len(u_cols)))
    trace = Trace(str(run["run_id"]), str(run["variant"]), name or str(run["variant"]), str(run.get("status", "ok")),
                  t, signals, limits)  # fmt: skip
    for j, col in enumerate(u_cols, start=1):
        trace.at_limit[j] = saturation_intervals(t, saturation_mask(signals[col], limits[j - 1]))
        if f"held{j}" in wide:
            trace.held[j] = saturation_intervals(t, np.nan_to_num(wide[f"held{j}"].to_numpy(dtype=float)) > 0.5)
    return trace


@dataclass
class Zoom:
    """What the zoom column shows: ``window`` (s) around the ``main`` one of the saturation ``episodes``.

    ``basis`` says which intervals make the episodes: ``"at its limit"``
    (``|u_j| = U_j``), or ``"held"`` when no run is ever at a limit but a
    strategy holds an input.  ``window`` is None (and ``episodes`` empty)
    when there is neither.
    """

    window: tuple | None = None
    episodes: list = field(default_factory=list)  # (start, end) of each episode (s), in time order
    main: int | None = None  # index of the episode the window shows
    basis: str = "at its limit"


def identical(a, b, rel=SAME_RUN):
    """Whether two traces draw the same: same samples, held flags and status, signals equal to ``rel`` of their range.

    Each signal ``x`` of both may differ by at most ``rel * (max - min)`` of
    ``x`` over both runs' samples (NaN where the other is NaN); a constant
    signal must be equal to ``rel`` of its magnitude (or 1e-300).
    """
    if a.status != b.status or a.limits != b.limits or a.held != b.held or set(a.signals) != set(b.signals):
        return False
    if a.t.shape != b.t.shape or not np.array_equal(a.t, b.t):
        return False
    for k, x in a.signals.items():
        y = b.signals[k]
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return False
        both = np.concatenate([x[np.isfinite(x)], y[np.isfinite(y)]])
        if not both.size:
            continue
        span = float(both.max() - both.min()) or max(float(np.abs(both).max()), 1e-300)
        with np.errstate(invalid="ignore"):
            if np.nanmax(np.abs(x - y), initial=0.0) > rel * span:
                return False
    return True


def merge_identical(traces):
    """The traces with each run drawn identically to an earlier one folded into it.

    The earlier trace keeps its variant's colour and style; its ``same``
    lists the folded runs' variants (``label`` reads ``wls = qp``) and its
    lanes name all of them.

    Parameters
    ----------
    traces : list of Trace
        In drawing order.

    Returns
    -------
    list of Trace
        The kept traces, in order.
    """
    kept = []
    for tr in traces:
        twin = next((k for k in kept if identical(k, tr)), None)
        if twin is None:
            kept.append(tr)
            continue
        if tr.variant not in (twin.variant, *twin.same):
            twin.same = (*twin.same, tr.variant)
        if tr.name != twin.name:
            twin.name = f"{twin.name} = {tr.name}"
    return kept


def zoom_window(traces):
    """The window the zoom column shows: the main saturation episode of ``traces`` with a margin.

    The intervals where some run has an actuator at its limit are gathered
    (where none is, the intervals where a strategy holds an input);
    intervals less than :data:`ZOOM_GAP` of the samples' span apart form one
    episode (so a one-sample saturation at start-up does not stretch the
    zoom over the whole run).  The window is the episode with the most time
    at the limit summed over the runs' actuators (the first of equals), from
    its first start to its last end, padded on both sides by
    :data:`ZOOM_PAD` of its length (at least :data:`ZOOM_MIN_PAD`), clipped
    to the span of the samples.

    Returns
    -------
    Zoom
    """
    spans = sorted(iv for tr in traces for ivs in tr.at_limit.values() for iv in ivs)
    basis = "at its limit"
    if not spans:
        spans, basis = sorted(iv for tr in traces for ivs in tr.held.values() for iv in ivs), "held"
    if not spans:
        return Zoom()
    t0 = min(float(tr.t[0]) for tr in traces if tr.t.size)
    t1 = max(float(tr.t[-1]) for tr in traces if tr.t.size)
    groups = [[spans[0]]]
    for a, b in spans[1:]:
        if a - max(e for _, e in groups[-1]) > ZOOM_GAP * (t1 - t0):
            groups.append([])
        groups[-1].append((a, b))
    episodes = [(g[0][0], max(e for _, e in g)) for g in groups]
    main = max(range(len(groups)), key=lambda k: (sum(b - a for a, b in groups[k]), -k))
    a, b = episodes[main]
    pad = max(ZOOM_PAD * (b - a), ZOOM_MIN_PAD)
    return Zoom((max(a - pad, t0), min(b + pad, t1)), episodes, main, basis)


# ----------------------------------------------------------------------------- lanes


def lanes_of(traces):
    """``(label, colour key, at-limit intervals, held intervals or None)`` per (run, actuator), in drawing order."""
    out = []
    for tr in traces:
        status = "" if tr.ok else f" ({tr.status})"
        for j in tr.actuators:
            out.append((f"{tr.name} u{j}{status}", tr.variant, tr.at_limit.get(j, []), tr.held.get(j)))
    return out


def draw_lanes(ax, lanes, colours, labels=True):
    """The lanes panel: a lane per (run, actuator), its at-limit bars in the variant's colour, its held bars black.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    lanes : list
        As :func:`lanes_of` gives them.
    colours : dict
        ``variant -> colour``.
    labels : bool
        Write each lane's label as a y tick label (the left column does, the zoom does not).

    Notes
    -----
    Lane ``i`` spans ``y = i - 0.5 .. i + 0.5`` (top to bottom); the at-limit
    bars cover its upper part, the held bars (gid ``"held"``) the lower
    third, so a strategy holding an input at the limit shows both.  The
    at-limit bars have gid ``"at_limit"``; an edge of their colour keeps a
    one-sample interval visible.
    """
    for i, (_, key, at_limit, held) in enumerate(lanes):
        colour = colours[key]
        top, height = AT_LIMIT_BAR
        bars = ax.barh([i + top] * len(at_limit), [b - a for a, b in at_limit], left=[a for a, _ in at_limit],
                       height=height, align="edge", color=colour, lw=0.6)  # fmt: skip
        for p in bars:
            p.set_gid("at_limit")
        top, height = HELD_BAR
        bars = ax.barh([i + top] * len(held or []), [b - a for a, b in held or []], left=[a for a, _ in held or []],
                       height=height, align="edge", color=HELD_COLOUR, lw=0.6)  # fmt: skip
        for p in bars:
            p.set_gid("held")
        if i:
            ax.axhline(i - 0.5, color="0.8", lw=0.5)
    ax.grid(alpha=0.3, axis="x")
    ax.tick_params(axis="y", length=0, labelsize=7.5, labelleft=labels)
    ax.tick_params(axis="x", labelsize=8)
    if not labels:  # the zoom shares the lanes (and their ticks) of the whole-run panel
        return
    ax.set_ylim(len(lanes) - 0.5, -0.5)
    ax.set_yticks(range(len(lanes)), [lab for lab, *_ in lanes])
    for tick, (_, key, *_) in zip(ax.get_yticklabels(), lanes):
        tick.set_color(colours[key])
