"""The time-history figure: a block of panels per grid point, the variants overlaid, a zoom, the lanes.

Each block has one panel per servo error ``s_j`` (mm) and per applied torque
``u_j`` (N m) with every variant of its grid point on the same axes, the
whole run on the left and a zoom on the saturation window on the right
(:func:`studies.report.time_lanes.zoom_window`), and below them the lanes
panel (:func:`studies.report.time_lanes.draw_lanes`).  Drawn with
matplotlib's object API (:class:`matplotlib.figure.Figure`), never pyplot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import ScaledTranslation

from .time_lanes import HELD_COLOUR, ZOOM_PAD, Zoom, draw_lanes, lanes_of, make_trace, merge_identical, zoom_window

#: Line style of the k-th variant of the figure (its colour is the report's colour of the variant).
LINESTYLES = ("-", "--", "-.", ":")
#: Height (in) of a signal panel; of a lane of the lanes panel, and the least height of that panel.
PANEL_HEIGHT, LANE_HEIGHT, MIN_LANES_HEIGHT = 1.5, 0.22, 0.6
#: The y labels of the whole-run panels sit this far (in) left of their axes, in every block alike.
LABEL_OFFSET = 0.55
#: Scale and unit of the signals ``s*`` (stored in m) and ``u*`` (N m).
UNITS = {"s": (1e3, "mm"), "u": (1.0, "N m")}


@dataclass
class Block:
    """The panels of one grid point.

    ``traces`` are the runs drawn (identical runs folded into one, see
    :func:`studies.report.time_lanes.merge_identical`); ``whole[name]`` and
    ``zoom[name]`` are the axes of signal ``name`` (``s1``, ``u1``, ...) over
    the whole run and over ``window`` (s; None, and no zoom axes, when no
    run of the block is at a limit or holds an input); ``lanes`` the lanes
    axes (whole run, zoom or None).
    """

    point: str
    traces: list
    shown: Zoom = field(default_factory=Zoom)  # what the zoom shows, and why
    whole: dict = field(default_factory=dict)
    zoom: dict = field(default_factory=dict)
    lanes: tuple = (None, None)

    @property
    def window(self):
        """Start and end (s) of the zoom, or None."""
        return self.shown.window

    @property
    def episodes(self):
        """How many separate saturation episodes the block has (the zoom shows the main one)."""
        return len(self.shown.episodes)


def time_histories(runs, timeseries, path, title=None, colours=None, dpi=100, save=None):
    """Draw :func:`draw_time_histories` and write it as one image.

    Parameters
    ----------
    runs, timeseries, title, colours
        As :func:`draw_time_histories`.
    path : path-like
        Output image (PNG).
    dpi : int
        Resolution of the PNG when ``save`` is None.
    save : callable or None
        ``save(fig, path)`` writes the figure (the report's palette PNG);
        ``Figure.savefig`` if None.

    Returns
    -------
    list of Block
    """
    fig, blocks = draw_time_histories(runs, timeseries, title=title, colours=colours)
    if save is None:
        fig.savefig(path, dpi=dpi, metadata={"Software": None})
    else:
        save(fig, path)
    return blocks


def draw_time_histories(runs, timeseries, title=None, colours=None):
    """Servo errors and torques of runs grouped by grid point, variants overlaid, with a zoom and lanes.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of ``runs.parquet`` to plot, in order: ``run_id``, ``variant``,
        ``label``, ``limits`` (N m), ``status``, and optionally ``point``
        (text of the grid point: the runs sharing it form one block, titled
        by it; without it, every run is one block).
    timeseries : pandas.DataFrame
        Tidy rows ``run_id, t, signal, value`` of those runs (signals ``s{j}``
        in m, ``u{j}`` in N m, optionally ``held{j}`` 0/1).
    title : str or None
        Figure title.
    colours : dict or None
        ``variant -> colour`` (the report's); matplotlib's cycle if None.

    Returns
    -------
    fig : matplotlib.figure.Figure
        11 in wide; per block :data:`PANEL_HEIGHT` per signal panel plus the lanes panel.
    blocks : list of Block

    Notes
    -----
    The k-th variant of ``runs`` is drawn in its colour with line style
    ``LINESTYLES[k % 4]`` and a line width decreasing from 2.6 to 1.4 with
    k.  Runs of a block whose drawn signals agree to 1e-6 of their range
    are drawn once, in the first one's colour and style, with one legend
    entry naming them all (``wls = qp``).  Torques are drawn as steps (each
    sample's torque is held until the next).

    Raises
    ------
    ValueError
        If no run has a stored ``s``, ``u`` or ``held`` signal.
    """
    variants = list(dict.fromkeys(runs["variant"]))
    colours = {v: (colours or {}).get(v, f"C{k % 10}") for k, v in enumerate(variants)}
    share = [k / max(len(variants) - 1, 1) for k in range(len(variants))]
    styles = {v: (LINESTYLES[k % len(LINESTYLES)], 2.6 - 1.2 * share[k]) for k, v in enumerate(variants)}
    blocks = _blocks(runs, timeseries)
    names = _signal_names(blocks)
    lane_h = [max(MIN_LANES_HEIGHT, LANE_HEIGHT * len(lanes_of(b.traces))) for b in blocks]
    legend, ncol = _legend_handles(blocks, colours, styles)
    legend_rows = math.ceil(len(legend) / ncol)
    height = sum(PANEL_HEIGHT * len(names) + h + 0.6 for h in lane_h) + 0.25 * legend_rows + (0.45 if title else 0.1)
    fig = Figure(figsize=(11, height), layout="constrained")
    grid = fig.add_gridspec(len(blocks), 1, height_ratios=[PANEL_HEIGHT * len(names) + h for h in lane_h])
    for k, block in enumerate(blocks):
        rows = grid[k].subgridspec(len(names) + 1, 2, height_ratios=[PANEL_HEIGHT] * len(names) + [lane_h[k]],
                                   width_ratios=(1.25, 1))  # fmt: skip
        _draw_block(fig, rows, block, names, colours, styles)
    fig.legend(handles=legend, labels=[h.get_label() for h in legend], loc="outside lower center", ncol=ncol,
               fontsize=8.5, frameon=False)  # fmt: skip
    if title:
        fig.suptitle(title, fontsize=11)
    return fig, blocks


def _blocks(runs, timeseries):
    """A :class:`Block` (no axes yet) per grid point of ``runs``, in order of first appearance."""
    points = runs["point"] if "point" in runs else [""] * len(runs)
    ts = timeseries[timeseries["signal"].astype(str).str.fullmatch(r"(s|u|held)\d+")]
    blocks = {}
    for point, (_, run) in zip(points, runs.iterrows()):
        blocks.setdefault(point, []).append(run)
    out = []
    for point, rows in blocks.items():
        variants = [r["variant"] for r in rows]
        traces = []
        for r in rows:
            wide = ts[ts["run_id"] == r["run_id"]].pivot(index="t", columns="signal", values="value").sort_index()
            if wide.empty:  # nothing stored to draw
                continue
            again = variants.count(r["variant"]) > 1  # repetitions: the lanes name the run too
            traces.append(make_trace(r, wide, f"{r['variant']} {r.get('label') or r['run_id'][:8]}" if again else None))
        if traces:
            traces = merge_identical(traces)
            out.append(Block(point, traces, zoom_window(traces)))
    if not out:
        raise ValueError("none of the runs has a stored s, u or held signal to draw")
    return out


def _signal_names(blocks):
    """Every stored ``s{j}`` then every ``u{j}`` of the blocks' runs, in index order."""
    found = {k for b in blocks for tr in b.traces for k in tr.signals}
    return sorted(found, key=lambda k: (k[0] != "s", int(k[1:])))


def _draw_block(fig, grid, block, names, colours, styles):
    """Draw one block's panels on ``grid`` (one row per signal, then the lanes; whole run left, zoom right)."""
    traces, window = block.traces, block.window
    for r, name in enumerate(names):
        first = block.whole.get(names[0])
        block.whole[name] = ax = fig.add_subplot(grid[r, 0], sharex=first)
        _signal_panel(ax, traces, name, colours, styles)
        scale, unit = UNITS[name[0]]
        ax.set_ylabel(f"{name} ({unit})", fontsize=9)
        shift = ScaledTranslation(-LABEL_OFFSET, 0, fig.dpi_scale_trans)
        ax.yaxis.set_label_coords(0, 0.5, transform=ax.transAxes + shift)  # aligned in every block
        if window:
            block.zoom[name] = az = fig.add_subplot(grid[r, 1], sharex=block.zoom.get(names[0]))
            _signal_panel(az, traces, name, colours, styles)
            _fit_y(az, traces, name, window, scale)
    lanes = lanes_of(traces)
    lw = fig.add_subplot(grid[len(names), 0], sharex=block.whole[names[0]])
    draw_lanes(lw, lanes, colours)
    lz = None
    if window:
        lz = fig.add_subplot(grid[len(names), 1], sharex=block.zoom[names[0]], sharey=lw)
        draw_lanes(lz, lanes, colours, labels=False)
        lz.set_xlim(*window)
        lz.set_xlabel("t (s)", fontsize=9)
    block.lanes = (lw, lz)
    t0, t1 = min(float(tr.t[0]) for tr in traces), max(float(tr.t[-1]) for tr in traces)
    lw.set_xlim(t0 - 0.005 * (t1 - t0), t1 + 0.005 * (t1 - t0))  # a bar at the start is not under the spine
    lw.set_xlabel("t (s)", fontsize=9)
    _decorate(fig, grid, block, names)


def _signal_panel(ax, traces, name, colours, styles):
    """Every trace's signal ``name`` on ``ax`` (a line per variant), and for a torque the limits ``+-U_j``."""
    scale, _ = UNITS[name[0]]
    for tr in traces:
        if name not in tr.signals:
            continue
        y = scale * tr.signals[name]
        ls, lw = styles[tr.variant]
        steps = "steps-post" if name[0] == "u" else "default"
        ax.plot(tr.t, y, color=colours[tr.variant], ls=ls, lw=lw, drawstyle=steps, label=tr.label)
        if not tr.ok and np.isfinite(y).any():  # where it stopped
            k = np.flatnonzero(np.isfinite(y))[-1]
            ax.plot(tr.t[k], y[k], marker="x", color=colours[tr.variant], ms=7, mew=1.5, ls="none")
    if name[0] == "u":
        j = int(name[1:])
        for U in sorted({tr.limits[j - 1] for tr in traces if len(tr.limits) >= j and np.isfinite(tr.limits[j - 1])}):
            for sign in (1, -1):
                ax.axhline(sign * U, color="k", lw=0.7, zorder=1.5, gid="limit")
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8, labelbottom=False)


def _fit_y(ax, traces, name, window, scale):
    """y-limits of a zoom panel fitted to the samples inside ``window`` (with a 6 % margin)."""
    lo, hi = window
    vals = [scale * tr.signals[name][(tr.t >= lo) & (tr.t <= hi)] for tr in traces if name in tr.signals]
    v = np.concatenate(vals) if vals else np.array([])
    v = v[np.isfinite(v)]
    if v.size:
        a, b = float(v.min()), float(v.max())
        m = 0.06 * (b - a) if b > a else max(0.1 * abs(a), 1e-6)
        ax.set_ylim(a - m, b + m)


def _decorate(fig, grid, block, names):
    """Titles, the window marked on the whole-run panels, or the note replacing an empty zoom column."""
    top = block.whole[names[0]]
    top.set_title(f"{block.point}: whole run" if block.point else "whole run", fontsize=9.5, loc="left",
                  fontweight="bold")  # fmt: skip
    if block.window is None:
        note = fig.add_subplot(grid[:, 1])
        note.set_axis_off()
        note.text(0.5, 0.5, "no actuator at its limit", ha="center", va="center", fontsize=9, color="0.35")
        return
    lo, hi = block.window
    for ax in [*block.whole.values(), block.lanes[0]]:
        for x in (lo, hi):
            ax.axvline(x, color="0.3", lw=0.8, ls=(0, (3, 2)), zorder=1, gid="zoom_window")
    a, b = block.shown.episodes[block.shown.main]
    main = f" (main of {block.episodes})" if block.episodes > 1 else ""
    block.zoom[names[0]].set_title(f"zoom {lo:.2f}-{hi:.2f} s: {block.shown.basis} {a:.2f}-{b:.2f} s{main}",
                                   fontsize=9.5, loc="left")  # fmt: skip
    block.zoom[names[0]].set_xlim(lo, hi)


def zoom_sentence(blocks):
    """What each block's zoom covers, one sentence for the caption.

    Parameters
    ----------
    blocks : list of Block

    Returns
    -------
    str
        E.g. ``"Zoom: 2.96-7.64 s of the 0-10 s run, the episode where some
        actuator is at its limit (3.50-7.10 s) with a 15 % margin."``
    """
    parts = []
    for block in blocks:
        where = f" at {block.point}" if block.point and len(blocks) > 1 else ""
        z = block.shown
        if z.window is None:
            parts.append(f"no zoom{where} (no actuator at its limit, no input held)")
            continue
        t0 = min(float(tr.t[0]) for tr in block.traces)
        t1 = max(float(tr.t[-1]) for tr in block.traces)
        (lo, hi), (a, b) = z.window, z.episodes[z.main]
        kind = "some actuator is at its limit" if z.basis == "at its limit" else "a strategy holds an input"
        text = f"{lo:.2f}-{hi:.2f} s{where} of the {t0:g}-{t1:g} s run, the episode where {kind} ({a:.2f}-{b:.2f} s)"
        if len(z.episodes) > 1:
            others = ", ".join(f"{x:.2f}-{y:.2f} s" for k, (x, y) in enumerate(z.episodes) if k != z.main)
            most = "at the limit" if z.basis == "at its limit" else "held"
            text += f", of {len(z.episodes)} the one with the most time {most} (the others: {others}, lanes only)"
        parts.append(text + f", with a {100 * ZOOM_PAD:g} % margin")
    return "Zoom: " + "; ".join(parts) + "."


def _legend_handles(blocks, colours, styles):
    """The legend's handles and number of columns: a row (or more) of lines, a row of the limits, window and bars.

    One line per drawn trace label (a variant, or identical runs ``wls = qp``),
    naming the status of its runs that did not end ok.
    """
    failed, first = {}, {}
    for tr in (tr for b in blocks for tr in b.traces):
        first.setdefault(tr.label, tr)
        if not tr.ok:
            failed.setdefault(tr.label, []).append(tr.status)
    lines = []
    for label, tr in first.items():
        ls, lw = styles[tr.variant]
        text = f"{label} ({', '.join(dict.fromkeys(failed[label]))}; x: where it stopped)" if label in failed else label
        lines.append(Line2D([], [], color=colours[tr.variant], ls=ls, lw=lw, label=text))
    marks = [
        Line2D([], [], color="k", lw=0.7, label="torque limits ±U_j"),
        Line2D([], [], color="0.3", lw=0.8, ls=(0, (3, 2)), label="zoom window"),
        Patch(color="0.6", label="lanes: at its limit (|u_j| = U_j), variant's colour"),
        Patch(color=HELD_COLOUR, label="lanes, thin: held by the strategy"),
    ]
    ncol = max(len(marks), min(len(lines), 5))
    blank = Line2D([], [], visible=False, label=" ")
    rows = [lines[i : i + ncol] for i in range(0, len(lines), ncol)] + [marks]
    rows = [r + [blank] * (ncol - len(r)) for r in rows]
    return [rows[i][c] for c in range(ncol) for i in range(len(rows))], ncol  # matplotlib fills column by column
