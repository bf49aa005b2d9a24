"""The trade-off between tracking error and actuator utilisation: its points, Pareto front and figure."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .drawing import g_formatter, save_png, variant_handles
from .score import run_scores
from .tables import count

#: Candidate label offsets (points) around a marker, nearest first; the first free one is taken.
OFFSETS = [(dx * r, dy * r) for r in (1.0, 1.6, 2.3, 3.2, 4.4) for dx, dy in
           ((14, 10), (14, -12), (-14, 10), (-14, -12), (16, 0), (-16, 0), (4, 18), (4, -18))]  # fmt: skip


def pareto_front(x, y):
    """Mask of the points not dominated when both ``x`` and ``y`` are minimised.

    A point is dominated if another is no worse in both and better in one;
    points with a NaN are never on the front.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(x.shape, bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        front[i] = not dominated.any()
    return front


def tradeoff_points(res):
    """Per-run and per-variant (error, utilisation) of the trade-off plot.

    ``error`` is the run's score (:func:`studies.report.score.run_scores`,
    mm: by default its worst row's ``s_j RMS``); ``utilisation`` the mean
    over actuators of ``u_j mean |u|/U`` (%).

    Returns
    -------
    per_run : pandas.DataFrame
        Columns ``variant``, ``utilisation``, ``error`` (ok runs).
    per_variant : pandas.DataFrame
        Index variant; the means of the ok runs, and ``pareto`` (bool).
    """
    ok = res.ok
    n_s, n_u = count(ok, r"s(\d+)_rms"), count(ok, r"u(\d+)_mean_utilisation")
    err = run_scores(ok, res.score, n_s) if n_s else pd.Series(np.nan, index=ok.index)
    use = ok[[f"u{j}_mean_utilisation" for j in range(1, n_u + 1)]].astype(float).mean(axis=1, skipna=False) * 100
    per_run = pd.DataFrame({"variant": ok["variant"], "utilisation": use, "error": err})
    per_variant = per_run.groupby("variant")[["utilisation", "error"]].mean(numeric_only=True)
    per_variant = per_variant.reindex([v for v in res.variants if v in per_variant.index])
    per_variant["pareto"] = pareto_front(per_variant["utilisation"], per_variant["error"])
    return per_run, per_variant


def pareto_figure(res, path):
    """Tracking error against actuator utilisation: every run (left), the variant means with the Pareto front (right).

    Returns
    -------
    pandas.DataFrame
        The per-variant points (see :func:`tradeoff_points`).
    """
    fig, per_variant = trade_off_drawing(res)
    save_png(fig, path)
    return per_variant


def trade_off_drawing(res):
    """The figure of :func:`pareto_figure` (a :class:`matplotlib.figure.Figure`) and its per-variant points."""
    per_run, per_variant = tradeoff_points(res)
    fig = Figure(figsize=(12, 5.4))
    ax_r, ax_m = fig.subplots(1, 2)
    for v in per_variant.index:
        pr = per_run[per_run["variant"] == v]
        ax_r.scatter(pr["utilisation"], pr["error"], s=30, facecolor="none", edgecolor=res.colours[v],
                     marker=res.markers[v], alpha=0.75, lw=1.1)  # fmt: skip
    positive = per_run["error"][per_run["error"] > 0]
    if len(positive) and positive.max() / positive.min() > 20:
        ax_r.set_yscale("log")
        g_formatter(ax_r.yaxis)
    ax_r.set_title("every ok run", fontsize=10)
    pts = per_variant.dropna(subset=["utilisation", "error"])
    _pareto_means(ax_m, pts, res)
    for ax in (ax_r, ax_m):
        ax.set_xlabel("actuator utilisation: mean over actuators\nof mean |u_j| / U_j (%)", fontsize=9)
        ax.set_ylabel(f"tracking error: {res.score.header.removeprefix('score: ')}", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    handles = variant_handles(res, list(per_variant.index))
    for h in handles:
        h.set_linestyle("none")
        h.set_markersize(8)
        h.set_markeredgewidth(1.8)
    ring = Line2D([], [], color="k", marker="o", ms=14, mfc="none", mew=1.2, ls="--", lw=1, label="Pareto front")
    handles.append(ring)
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), fontsize=8.5, frameon=False)
    missing = [v for v in res.variants if v not in pts.index]
    title = f"{res.name}: tracking error against actuator utilisation"
    if missing:
        title += f"\n(not drawn, no utilisation -- no finite limit -- or no ok run: {', '.join(missing)})"
    fig.suptitle(title, fontsize=11)
    rows = math.ceil(len(handles) / 5)
    ax_m.margins(0.25)
    fig.tight_layout(rect=(0, (0.3 * rows + 0.1) / 5.4, 1, 1))
    _label_points(ax_m, pts, res)  # after the layout: placed where they will be drawn
    return fig, per_variant


def _pareto_means(ax, pts, res):
    """The variant means ``pts`` on ``ax``, the Pareto front ringed and joined by a dashed step line."""
    front = pts[pts["pareto"]].sort_values("utilisation")
    if len(front):
        ax.step(front["utilisation"], front["error"], where="post", color="k", ls="--", lw=1, zorder=2)
        ax.scatter(front["utilisation"], front["error"], s=520, facecolor="none", edgecolor="k", lw=1.2, zorder=3)
    for k, (v, p) in enumerate(pts.iterrows()):
        ax.scatter(p["utilisation"], p["error"], s=200 - 110 * k / max(len(pts), 1), facecolor="none",
                   edgecolor=res.colours[v], marker=res.markers[v], lw=2, zorder=4)  # fmt: skip
    ax.set_title("mean of each variant; Pareto front ringed", fontsize=10)


def _label_points(ax, pts, res):
    """Name each point without overlap: coinciding points (1 % of the span) share a label, placed greedily.

    Each label takes the first offset of :data:`OFFSETS` whose box (estimated
    from the text's size) overlaps no label placed before, no marker and
    stays inside the axes (else the one with the fewest overlaps); a leader
    line joins it to its point.
    """
    if pts.empty:
        return
    x, y = pts["utilisation"].to_numpy(), pts["error"].to_numpy()
    sx = max(np.ptp(x), 1e-12 + 1e-3 * abs(x).max())
    sy = max(np.ptp(y), 1e-12 + 1e-3 * abs(y).max())
    groups = []
    for i in range(len(pts)):
        g = next((g for g in groups if abs(x[i] - x[g[0]]) <= 0.01 * sx and abs(y[i] - y[g[0]]) <= 0.01 * sy), None)
        if g is None:
            groups.append([i])
        else:
            g.append(i)
    ax.get_xlim(), ax.get_ylim()  # settle the (lazy) autoscaled limits before mapping data to pixels
    scale = ax.figure.dpi / 72  # points to pixels
    anchors = ax.transData.transform(np.column_stack([x, y]))  # pixels
    frame = ax.get_window_extent()
    markers = [(mx, my, 6 * scale) for mx, my in anchors]  # circles of 6 pt
    boxes = []
    for g in groups:
        names = [pts.index[k] for k in g]
        w, h = scale * 4.3 * max(map(len, names)), scale * 10.5 * len(names)  # 7.5 pt text
        px, py = anchors[g[0]]
        hits = [_hits(_box(px + dx * scale, py + dy * scale, w, h, dx), boxes, markers, frame) for dx, dy in OFFSETS]
        dx, dy = OFFSETS[int(np.argmin(hits))]  # the nearest free place, else the one with the fewest overlaps
        boxes.append(_box(px + dx * scale, py + dy * scale, w, h, dx))
        ax.annotate("\n".join(names), (x[g[0]], y[g[0]]), xytext=(dx, dy), textcoords="offset points", fontsize=7.5,
                    color=res.colours[names[0]], va="center", ha="left" if dx >= 0 else "right",
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6})  # fmt: skip


def _box(x, y, w, h, dx):
    """Pixel box ``(x0, y0, x1, y1)`` of a label anchored at ``(x, y)``, left-aligned if ``dx >= 0``, centred in y."""
    x0 = x if dx >= 0 else x - w
    return (x0, y - h / 2, x0 + w, y + h / 2)


def _hits(box, boxes, markers, frame):
    """How many of the other ``boxes`` and ``markers`` (x, y, radius) ``box`` overlaps; +10 if it leaves ``frame``."""
    x0, y0, x1, y1 = box
    outside = 10 * (x0 < frame.x0 or x1 > frame.x1 or y0 < frame.y0 or y1 > frame.y1)
    labels = sum(x0 < b[2] and b[0] < x1 and y0 < b[3] and b[1] < y1 for b in boxes)
    return outside + labels + sum(x0 - r < mx < x1 + r and y0 - r < my < y1 + r for mx, my, r in markers)
