"""The trade-off between tracking error and actuator utilisation: its points, Pareto front and figure."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .drawing import g_formatter, save_png, variant_handles
from .tables import count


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

    ``error`` is the mean over servo rows of ``s_j RMS`` (mm);
    ``utilisation`` the mean over actuators of ``u_j mean |u|/U`` (%).

    Returns
    -------
    per_run : pandas.DataFrame
        Columns ``variant``, ``utilisation``, ``error`` (ok runs).
    per_variant : pandas.DataFrame
        Index variant; the means of the ok runs, and ``pareto`` (bool).
    """
    ok = res.ok
    n_s, n_u = count(ok, r"s(\d+)_rms"), count(ok, r"u(\d+)_mean_utilisation")
    err = ok[[f"s{j}_rms" for j in range(1, n_s + 1)]].astype(float).mean(axis=1, skipna=False) * 1e3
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
        ax.set_ylabel("tracking error: mean over rows of s_j RMS (mm)", fontsize=9)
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
    fig.tight_layout(rect=(0, (0.3 * rows + 0.1) / 5.4, 1, 1))
    save_png(fig, path)
    return per_variant


def _pareto_means(ax, pts, res):
    """The variant means ``pts`` on ``ax``, the Pareto front ringed and joined by a dashed step line."""
    front = pts[pts["pareto"]].sort_values("utilisation")
    if len(front):
        ax.step(front["utilisation"], front["error"], where="post", color="k", ls="--", lw=1, zorder=2)
        ax.scatter(front["utilisation"], front["error"], s=520, facecolor="none", edgecolor="k", lw=1.2, zorder=3)
    for k, (v, p) in enumerate(pts.iterrows()):
        ax.scatter(p["utilisation"], p["error"], s=200 - 110 * k / max(len(pts), 1), facecolor="none",
                   edgecolor=res.colours[v], marker=res.markers[v], lw=2, zorder=4)  # fmt: skip
    _label_points(ax, pts, res)
    ax.set_title("mean of each variant; Pareto front ringed", fontsize=10)


def _label_points(ax, pts, res):
    """Name each point; points that coincide (within 1 % of the span) share one label."""
    if pts.empty:
        return
    x, y = pts["utilisation"].to_numpy(), pts["error"].to_numpy()
    sx = max(np.ptp(x), 1e-12 + 1e-3 * abs(x).max())
    sy = max(np.ptp(y), 1e-12 + 1e-3 * abs(y).max())
    groups = []
    for i in range(len(pts)):
        for g in groups:
            j = g[0]
            if abs(x[i] - x[j]) <= 0.01 * sx and abs(y[i] - y[j]) <= 0.01 * sy:
                g.append(i)
                break
        else:
            groups.append([i])
    for n, g in enumerate(groups):
        i = g[0]
        names = [pts.index[k] for k in g]
        ax.annotate("\n".join(names), (x[i], y[i]), xytext=(14, 10 - 26 * (n % 2)), textcoords="offset points",
                    fontsize=7.5, color=res.colours[names[0]], va="center",
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6})  # fmt: skip
    ax.margins(0.25)
