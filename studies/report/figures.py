"""The report's figures under ``figures/``: metrics against each swept axis and heat maps.

:func:`build_figures` writes them all, the trade-off
(:mod:`studies.report.tradeoff`) and the time histories
(:mod:`studies.report.time_histories`) included.  Figures are drawn with
matplotlib's object API (:class:`matplotlib.figure.Figure`), so neither
pyplot nor a backend switch is needed and a notebook's backend is left alone.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib import figure as mpl_figure
from matplotlib.colors import LogNorm, Normalize

from .drawing import g_formatter, save_png, variant_handles
from .tables import metric_columns
from .time_histories import caption_path, select_time_histories, time_history_figure
from .tradeoff import pareto_figure
from .values import fmt

#: Folder of the figures, in the results folder.
FIGURES = "figures"
#: Prefixes of the figure files the report writes (stale ones are removed).
FIGURE_PREFIXES = ("metrics_vs_", "heatmap_", "pareto", "time_histories")
logger = logging.getLogger(__name__)

AXIS_UNITS = {
    "limits": "N m",
    "trajectory.speed": "1/s",
    "h": "s",
    "duration": "s",
    "gains.P": "1/s^2",
    "gains.D": "1/s",
    "measurement.noise": "m",
    "measurement.quantization": "m",
    "trajectory.width": "m",
    "trajectory.y": "m",
    "trajectory.t_center": "s",
    "trajectory.x_center": "m",
}

PARETO_CAPTION = (
    "Tracking error (each run's score, as the comparison table ranks) against actuator utilisation "
    "(mean over actuators of mean "
    "|u_j|/U_j); small faint markers: each ok run; large hollow markers: the mean of each variant; black rings "
    "and dashed line: the Pareto front of the variant means (no other variant has both lower error and lower "
    "utilisation)."
)
TIME_CAPTION = (
    "The chosen runs, one block per grid point with its variants overlaid on shared axes, each in its colour "
    "(line style and width tell overlapping variants apart; variants whose runs are identical, to 1e-6 of each "
    "signal's range, are drawn once and named together, as 'wls = qp'): servo errors s_j (mm) and applied torques "
    "u_j (N m; thin black lines: the limits ±U_j) over the whole run (left) and zoomed on the saturation episode "
    "(right; dashed lines mark it on the left): the intervals where some run has an actuator at its limit (held "
    "inputs if none is) less than a tenth of the run apart, the one with the most time at the limit, with a 15 % "
    "margin (no zoom if there is none). Below each block, one lane per variant and actuator: bars in the variant's "
    "colour where |u_j| = U_j (the time at the limit the tables count), thin black bars where the strategy held "
    "the input (at the limit or inside the box). A run that failed is drawn up to where it stopped (x)."
)


@dataclass
class Figure:
    """A figure of the report: file name (under ``figures/``), caption, section."""

    file: str
    caption: str
    section: str


def _axis_label(axis):
    units = [AXIS_UNITS.get(c) for c in axis.columns]
    if any(units):
        return " / ".join(f"{c} ({u})" if u else c for c, u in zip(axis.columns, units))
    return axis.name


# ----------------------------------------------------------------------------- metrics against an axis


def metric_axis_figure(res, axis, path):
    """Each metric against one swept axis, one line per variant (mean over the other axes).

    Parameters
    ----------
    res : StudyResults
    axis : Axis
    path : path-like
        Output PNG.
    """
    metrics = metric_columns(res.runs)
    ncol = 2
    nrow = math.ceil(len(metrics) / ncol)
    fig = mpl_figure.Figure(figsize=(11, 2.7 * nrow + 1.0))
    axs = fig.subplots(nrow, ncol, squeeze=False)
    drawn = []
    for ax, c in zip(axs.flat, metrics):
        _metric_panel(ax, res, axis, c, drawn)
    for ax in list(axs.flat)[len(metrics) :]:
        ax.set_visible(False)
    others = [a.name for a in res.axes if a is not axis]
    sub = f" (mean over {', '.join(others)})" if others else ""
    if res.repeat_key:
        sub += f"; bands: lowest to highest over the {res.runs[res.repeat_key].nunique()} noise seeds"
    fig.suptitle(f"{res.name}: metrics against {axis.name}{sub}", fontsize=11)
    ordered = [v for v in res.variants if v in drawn]
    fig.legend(handles=variant_handles(res, ordered), loc="lower center", ncol=min(len(ordered), 5), fontsize=8.5,
               frameon=False)  # fmt: skip
    legend_rows = math.ceil(len(ordered) / 5)
    fig.tight_layout(rect=(0, (0.3 * legend_rows + 0.15) / (2.7 * nrow + 1.0), 1, 1))
    save_png(fig, path)


def _metric_panel(ax, res, axis, c, drawn):
    """One metric ``c`` against ``axis`` on ``ax``, a line per variant; the variants drawn join ``drawn``."""
    ok = res.ok
    logy = c.metric.log
    for v in res.variants:
        sub = ok[ok["variant"] == v]
        if sub.empty:
            continue
        vals = sub[c.source].astype(float) * c.metric.scale
        y = vals.groupby(sub[axis.key]).mean().dropna()
        if y.empty:
            continue
        xs = np.asarray([axis.position(k) for k in y.index])
        o = np.argsort(xs)
        share = res.variants.index(v) / max(len(res.variants), 1)
        # earlier variants wider, markers hollow: identical results stay visible on top of each other
        ax.plot(xs[o], y.to_numpy()[o], color=res.colours[v], marker=res.markers[v], mfc="none",
                ms=7 - 3 * share, mew=1.2, lw=2.6 - 1.6 * share)  # fmt: skip
        band = repetition_band(vals, sub, axis.key, res.repeat_key, y.index)
        if band is not None:
            ax.fill_between(xs[o], band[0][o], band[1][o], color=res.colours[v], alpha=0.15, lw=0)
        if v not in drawn:
            drawn.append(v)
        logy = logy and bool((y > 0).all())
    ax.set_ylabel(c.label, fontsize=9)
    ax.set_xlabel(_axis_label(axis), fontsize=9)
    if logy and ax.has_data():
        ax.set_yscale("log")
        g_formatter(ax.yaxis)
    if not axis.numeric:
        ax.set_xticks(range(len(axis.values)), axis.ticks, fontsize=8)
        ax.set_xlim(-0.4, len(axis.values) - 0.6)
    elif len(axis.values) <= 12:
        ax.set_xticks(axis.values, axis.ticks, fontsize=8)
    ax.grid(alpha=0.3, which="both")


def repetition_band(vals, runs, key, repeat_key, index):
    """Lowest and highest curve over the repetitions: each seed's mean over the other axes, per axis value.

    Parameters
    ----------
    vals : pandas.Series
        Metric values of the variant's ok runs (display unit).
    runs : pandas.DataFrame
        The same runs (for the axis and the seed columns).
    key : str
        The axis column.
    repeat_key : str or None
        The column the runs are repeated over; None: no band.
    index : pandas.Index
        The axis values of the drawn line, in its order.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray) or None
        Band bottom and top at each value of ``index``; None without repetitions.
    """
    if repeat_key is None or runs[repeat_key].nunique() < 2:
        return None
    per_seed = vals.groupby([runs[key], runs[repeat_key]]).mean().unstack(repeat_key)
    per_seed = per_seed.reindex(index)
    return per_seed.min(axis=1).to_numpy(), per_seed.max(axis=1).to_numpy()


# ----------------------------------------------------------------------------- heat maps


def heatmap_figure(res, column, path):
    """A heat map per variant of one metric over a two-axis grid (shared colour scale).

    Parameters
    ----------
    res : StudyResults
        With exactly two swept axes.
    column : TableColumn
        The metric (its mean over runs at a grid point is shown).
    path : path-like
        Output PNG.
    """
    grids = _heatmap_grids(res, column)
    norm, use_log = _heatmap_norm(grids, column)
    n = len(res.variants)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig = mpl_figure.Figure(figsize=(3.6 * ncol + 1.2, 2.9 * nrow + 0.8))
    axs = fig.subplots(nrow, ncol, squeeze=False)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
    image = None
    for ax, v in zip(axs.flat, res.variants):
        image = _heatmap_panel(ax, res, v, grids[v], cmap, norm)
    for ax in list(axs.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{res.name}: {column.label}, mean over runs at each grid point", fontsize=11)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    cax = fig.add_axes((0.92, 0.12, 0.018, 0.76))
    if image is not None:
        cb = fig.colorbar(image, cax=cax, label=column.label)
        if use_log:
            g_formatter(cb.ax.yaxis)
    save_png(fig, path)


def _heatmap_grids(res, column):
    """``{variant: array (y values x x values)}`` of the mean of ``column`` at each grid point (NaN: no ok run)."""
    ax_x, ax_y = res.axes
    ok = res.ok
    grids = {}
    for v in res.variants:
        sub = ok[ok["variant"] == v]
        g = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
        vals = (sub[column.source].astype(float) * column.metric.scale).groupby([sub[ax_y.key], sub[ax_x.key]]).mean()
        for (yv, xv), val in vals.items():
            g[ax_y.values.index(yv), ax_x.values.index(xv)] = val
        grids[v] = g
    return grids


def _heatmap_norm(grids, column):
    """The shared colour scale: logarithmic for a log metric spanning more than a factor 20."""
    allv = np.concatenate([g.ravel() for g in grids.values()])
    finite = allv[np.isfinite(allv)]
    positive = finite[finite > 0]
    use_log = column.metric.log and positive.size and positive.size == finite.size
    use_log = use_log and positive.max() / positive.min() > 20
    if use_log:
        return LogNorm(vmin=positive.min(), vmax=positive.max()), use_log
    return Normalize(vmin=finite.min() if finite.size else 0, vmax=finite.max() if finite.size else 1), use_log


def _heatmap_panel(ax, res, v, g, cmap, norm):
    """The heat map of variant ``v`` with each cell's value written in it; the image."""
    ax_x, ax_y = res.axes
    image = ax.imshow(np.ma.masked_invalid(g), origin="lower", aspect="auto", cmap=cmap, norm=norm)
    for (r, c), val in np.ndenumerate(g):
        rgba = cmap(norm(val)) if np.isfinite(val) else (0.85, 0.85, 0.85, 1)
        light = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] > 0.55
        ax.text(c, r, fmt(val) if np.isfinite(val) else "failed", ha="center", va="center", fontsize=7,
                color="k" if light else "w")  # fmt: skip
    ax.set_xticks(range(len(ax_x.values)), ax_x.ticks, fontsize=8)
    ax.set_yticks(range(len(ax_y.values)), ax_y.ticks, fontsize=8)
    ax.set_xlabel(_axis_label(ax_x), fontsize=8.5)
    ax.set_ylabel(_axis_label(ax_y), fontsize=8.5)
    ax.set_title(v, fontsize=9.5, color=res.colours[v], fontweight="bold")
    for spine in ax.spines.values():
        spine.set_edgecolor(res.colours[v])
        spine.set_linewidth(2)
    return image


# ----------------------------------------------------------------------------- all of them


def _slug(text):
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower()


def build_figures(res, folder):
    """Write every figure under ``folder``, and remove stale ones the report wrote before.

    Returns
    -------
    figures : list of Figure
    notes : dict
        ``section -> list of notes`` (sections ``metrics``, ``heatmaps``, ``tradeoff``, ``time``).
    how : str
        How the time histories were chosen.
    tradeoff : pandas.DataFrame or None
        The per-variant points of the trade-off figure (None without ok runs).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figs, notes = [], {"metrics": [], "heatmaps": [], "tradeoff": [], "time": []}
    tradeoff = None
    if res.ok.empty:
        notes["metrics"].append("No run ended ok: there is nothing to plot.")
    else:
        figs += _axis_figures(res, folder, notes)
        figs += _heatmaps(res, folder, notes)
        tradeoff = pareto_figure(res, folder / "pareto.png")
        figs.append(Figure("pareto.png", PARETO_CAPTION, "tradeoff"))
    kept = not res.has_timeseries and (folder / "time_histories.png").exists()
    if kept:  # the results policy: the time series is not committed, the figure drawn from it is
        _, how, th_notes = select_time_histories(res)  # the choice needs runs.parquet alone
        notes["time"].extend(th_notes)  # the same text as when drawn: a rebuilt report equals the committed one
        logger.info(
            f"{folder / 'time_histories.png'}: kept as drawn when the study ran (no timeseries.parquet to redraw it)"
        )
        figs.append(Figure("time_histories.png", _time_caption(folder), "time"))
    else:
        chosen, how, th_notes = time_history_figure(res, folder / "time_histories.png")
        notes["time"].extend(th_notes)
        if len(chosen):
            figs.append(Figure("time_histories.png", _time_caption(folder), "time"))
        else:
            notes["time"].append("No time history to draw.")
    written = {f.file for f in figs}
    for p in [*folder.glob("*.png"), caption_path(folder / "time_histories.png")]:
        if p.stem not in {Path(f).stem for f in written} and p.name.startswith(FIGURE_PREFIXES) and p.exists():
            p.unlink()
    return figs, notes, how, tradeoff


def _time_caption(folder):
    """The time histories' caption: :data:`TIME_CAPTION` and what the drawing recorded of its zoom and seed."""
    drawn = caption_path(folder / "time_histories.png")
    return f"{TIME_CAPTION} {drawn.read_text().strip()}" if drawn.exists() else TIME_CAPTION


def _axis_figures(res, folder, notes):
    figs = []
    for ax in res.axes:
        f = f"metrics_vs_{_slug(ax.name)}.png"
        metric_axis_figure(res, ax, folder / f)
        others = [a.name for a in res.axes if a is not ax]
        avg = f", averaged over {', '.join(others)}" if others else ""
        caption = f"Every metric against {ax.name}, one line per variant (mean of its ok runs{avg})."
        if res.repeat_key:
            caption += (" Shaded bands: from the lowest to the highest of the same mean taken over each "
                        "noise seed's runs alone.")  # fmt: skip
        figs.append(Figure(f, caption, "metrics"))
    if not res.axes:
        notes["metrics"].append("The study sweeps no axis: the comparison table holds every value.")
    return figs


def _heatmaps(res, folder, notes):
    figs = []
    if len(res.axes) == 2:
        for c in metric_columns(res.runs):
            if c.metric.template == "s{j}_rms":
                f = f"heatmap_{c.source}.png"
                heatmap_figure(res, c, folder / f)
                caption = (
                    f"{c.label} over the {res.axes[0].name} x {res.axes[1].name} grid, one panel per variant, "
                    "one colour scale; grey cells: no ok run."
                )
                figs.append(Figure(f, caption, "heatmaps"))
    elif len(res.axes) > 2:
        notes["heatmaps"].append(f"The study sweeps {len(res.axes)} axes; heat maps are drawn for two-axis grids only.")
    else:
        swept = f"one axis ({res.axes[0].name})." if res.axes else "none."
        notes["heatmaps"].append("Heat maps need a two-axis grid; this study sweeps " + swept)
    return figs
