"""Time histories in the manner of the seed's figure 2: which runs, and the figure of their servo errors and torques.

Figures are drawn with matplotlib's object API (:class:`matplotlib.figure.Figure`),
so neither pyplot nor a backend switch is needed and a notebook's backend is left alone.
"""

from __future__ import annotations

import json
import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .drawing import DPI, save_png
from .tables import count, grid_point

#: At most this many runs are drawn as time histories.
MAX_TIME_HISTORIES = 12
#: Line style of servo row / actuator j (1-based: j = 1 solid, 2 dashed, ...).
LINESTYLES = ("-", "--", ":", "-.")
#: Shading of the intervals where actuator j is at its limit.
SHADES = (
    {"color": "0.55", "alpha": 0.28, "lw": 0},
    {"facecolor": "none", "edgecolor": "0.45", "hatch": "////", "lw": 0},
)
#: Relative tolerance of "at the limit" (as :func:`studies.metrics.run_metrics`).
AT_LIMIT = 1e-9


# ----------------------------------------------------------------------------- which runs


def select_time_histories(res):
    """Runs drawn as time histories, and notes on what is not drawn.

    The spec's ``[report] show`` (labels or run ids, from ``manifest.json``)
    selects them; without it, every variant at one grid point: the one,
    among the points where every variant has an ok run, with the largest
    spread of the tracking error (max/min over the variants of the mean
    over rows of ``s_j RMS``).  Without swept axes, every run.  At most
    :data:`MAX_TIME_HISTORIES` runs.

    Returns
    -------
    chosen : pandas.DataFrame
        Rows of ``runs`` in drawing order.
    how : str
        One sentence on how they were chosen.
    notes : list of str
    """
    runs = res.runs
    show = ((res.manifest.get("spec") or {}).get("report") or {}).get("show") or []
    notes = []
    if show:
        chosen, how = _shown(runs, show, notes)
    elif not res.axes:
        chosen = runs
        how = "Every run (the study has no swept axis)."
    else:
        chosen, how = _most_different_point(res)
    if len(chosen) > MAX_TIME_HISTORIES:
        notes.append(f"{len(chosen)} runs selected; only the first {MAX_TIME_HISTORIES} are drawn.")
        chosen = chosen.iloc[:MAX_TIME_HISTORIES]
    return chosen, how, notes


def _shown(runs, show, notes):
    """The runs ``[report] show`` names (labels or run ids), in its order; a note per name matching none."""
    picked = []
    for s in show:
        hit = runs[(runs["label"] == s) | (runs["run_id"] == s)]
        if hit.empty:
            notes.append(f"[report] show names {s!r}, which matches no stored run.")
        picked.extend(i for i in hit.index if i not in picked)
    return runs.loc[picked], f"The runs the spec's [report] show selects ({', '.join(map(str, show))})."


def _most_different_point(res):
    """Every variant at the grid point where their tracking errors differ most (see :func:`select_time_histories`)."""
    runs = res.runs
    keys = [a.key for a in res.axes]
    ok = res.ok.copy()
    n_s = count(ok, r"s(\d+)_rms")
    ok["_err"] = ok[[f"s{j}_rms" for j in range(1, n_s + 1)]].astype(float).mean(axis=1)
    best, best_key, best_spread = None, None, 0.0
    for point, grp in ok.groupby(keys, sort=True, dropna=False):
        per_v = grp.groupby("variant")["_err"].mean()
        complete = len(per_v) == len(res.variants)
        spread = float(np.log(per_v.max() / per_v.min())) if (per_v > 0).all() and len(per_v) > 1 else 0.0
        key = (complete, len(per_v), spread)
        if best_key is None or key > best_key:
            best, best_key, best_spread = point, key, spread
    if best is None:
        return runs.iloc[:0], "No ok run to draw."
    point = best if isinstance(best, tuple) else (best,)
    mask = np.ones(len(ok), bool)
    for k, val in zip(keys, point):
        mask &= (ok[k] == val).to_numpy()
    sel = ok[mask].drop_duplicates("variant")
    order = {v: i for i, v in enumerate(res.variants)}
    chosen = runs.loc[sorted(sel.index, key=lambda i: order[runs.loc[i, "variant"]])]
    text = grid_point(res, runs.loc[chosen.index[0]])
    how = (
        f"Every variant at {text}: of the grid points where every variant ran ok, the one where the "
        f"variants' tracking errors differ most (max/min of the mean s_j RMS = {math.exp(best_spread):.3g})."
    )
    return chosen, how


def time_history_figure(res, path):
    """Figure-2 style time histories of :func:`select_time_histories` (no file if nothing to draw).

    Returns
    -------
    chosen : pandas.DataFrame
        The runs drawn.
    how : str
    notes : list of str
    """
    chosen, how, notes = select_time_histories(res)
    ts = res.timeseries(chosen["run_id"]) if len(chosen) else None
    if ts is not None and len(ts):
        has = set(ts["run_id"])
        for _, r in chosen[~chosen["run_id"].isin(has)].iterrows():
            notes.append(f"{r['label'] or r['run_id']} ({r['variant']}, {r['status']}) has no stored time series.")
        chosen = chosen[chosen["run_id"].isin(has)]
    else:
        if len(chosen):
            notes.append("None of the selected runs has a stored time series.")
        chosen = chosen.iloc[:0]
    for _, r in chosen[chosen["status"] != "ok"].iterrows():
        notes.append(
            f"{r['label'] or r['run_id']} ({r['variant']}) ended with {r['status']}: drawn up to where it stopped."
        )
    if chosen.empty:
        return chosen, how, notes
    titles = {}
    for _, r in chosen.iterrows():
        parts = [r["variant"]]
        if res.axes:
            parts.append(grid_point(res, r))
        elif not r["label"]:
            parts.append(r["run_id"])
        titles[r["run_id"]] = ", ".join(parts)
    colours = {r["run_id"]: res.colours[r["variant"]] for _, r in chosen.iterrows()}
    desc = res.manifest.get("description") or res.name
    time_histories(chosen, ts, path, title=desc, colours=colours, titles=titles, dpi=DPI, save=save_png)
    return chosen, how, notes


# ----------------------------------------------------------------------------- saturation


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
    u : array_like
        Applied torque samples (N m); NaN (no torque applied) is never saturated.
    limit : float
        The actuator's bound ``U`` (N m); ``inf`` for none.
    held : array_like or None
        The ``held`` flags of the same samples (1 where the strategy held the input).

    Returns
    -------
    numpy.ndarray of bool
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
    t : array_like
        Increasing sample times (s).
    mask : array_like of bool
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


# ----------------------------------------------------------------------------- drawing


def _indexed(wide, prefix):
    """Columns ``prefix1, prefix2, ...`` of a wide frame in index order."""
    cols = [c for c in wide.columns if c.startswith(prefix) and c[len(prefix) :].isdigit()]
    return sorted(cols, key=lambda c: int(c[len(prefix) :]))


def time_histories(runs, timeseries, path, title=None, colours=None, titles=None, dpi=100, save=None):
    """One row per run: servo errors (mm) left, torques (N m) right, limits drawn, saturation shaded.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of ``runs.parquet`` to plot, in order (``label`` names the row
        unless ``titles`` does).
    timeseries : pandas.DataFrame
        Tidy rows of those runs (signals ``s*``, ``u*``, optionally ``held*``).
    path : path-like
        Output image (PNG).
    title : str or None
        Figure title.
    colours : dict or None
        ``run_id -> colour`` of each run's lines (the report's colour of its
        strategy variant); matplotlib's first colour if None.
    titles : dict or None
        ``run_id -> text`` naming each row.
    dpi : int
        Resolution of the PNG.
    save : callable or None
        ``save(fig, path)`` writes the figure (the report's palette PNG);
        ``Figure.savefig`` if None.

    Notes
    -----
    Row / actuator ``j`` is drawn solid (1), dashed (2), dotted (3); the
    limits ``+-U_j`` are black lines of the same style; intervals where
    actuator ``j`` is at its limit (``|u_j| = U_j``, what the tables count)
    are shaded on both panels, grey for actuator 1, hatched for actuator 2;
    intervals where the strategy held input ``j`` (at the limit or inside the
    box) are a black strip along the top of the torque panel (the second
    input's just below the first's).
    """
    k = len(runs)
    colours = colours or {}
    titles = titles or {}
    height = 2.35 * k + 1.1
    fig = Figure(figsize=(11, height))
    axes = fig.subplots(k, 2, squeeze=False, sharex=True)
    n_act = 0
    for row, (_, run) in zip(axes, runs.iterrows()):
        rid = run["run_id"]
        ts = timeseries[timeseries["run_id"] == rid]
        wide = ts.pivot(index="t", columns="signal", values="value").sort_index()
        name = titles.get(rid) or run.get("label") or rid
        n_act = max(n_act, _draw_run(row, run, wide, colours.get(rid, "C0"), name))
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles = _legend_handles(n_act)
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8.5, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1 - (0.3 / height if title else 0)))
    if save is None:
        fig.savefig(path, dpi=dpi, metadata={"Software": None})
    else:
        save(fig, path)


def _draw_run(row, run, wide, colour, name):
    """Draw one run on its pair of axes ``row`` (errors, torques); the number of actuators."""
    ax_s, ax_u = row
    t = wide.index.to_numpy()
    u_cols = _indexed(wide, "u")
    for j, sig in enumerate(u_cols):
        U = limit_of(run["limits"], j)
        for a, b in saturation_intervals(t, saturation_mask(wide[sig], U)):  # |u| at the limit, as the table counts
            for ax in row:
                ax.axvspan(a, b, **SHADES[j % len(SHADES)], zorder=0)
        if f"held{j + 1}" in wide:  # held by the strategy (possibly inside the box): a strip along the top
            held = np.nan_to_num(wide[f"held{j + 1}"].to_numpy(dtype=float)) > 0.5
            for a, b in saturation_intervals(t, held):
                ax_u.axvspan(a, b, ymin=0.96 - 0.05 * j, ymax=1.0 - 0.05 * j, color="k", alpha=0.55, lw=0, zorder=3)
    for j, sig in enumerate(_indexed(wide, "s")):
        ax_s.plot(t, 1e3 * wide[sig], color=colour, ls=LINESTYLES[j % 4], lw=1.1)
    ax_s.set_ylabel("servo error (mm)")
    ax_s.set_title(str(name), fontsize=9.5, loc="left", color=colour, fontweight="bold")
    drawn = set()
    for j, sig in enumerate(u_cols):
        ax_u.plot(t, wide[sig], color=colour, ls=LINESTYLES[j % 4], lw=1.1)
        U = limit_of(run["limits"], j)
        if np.isfinite(U) and U not in drawn:
            drawn.add(U)
            for sign in (1, -1):
                ax_u.axhline(sign * U, color="k", ls=LINESTYLES[j % 4], lw=0.8, zorder=1.5)
    ax_u.set_ylabel("applied torque (N m)")
    if run.get("status", "ok") != "ok":
        ax_u.set_title(f"{run['status']}: drawn up to where the run stopped", fontsize=9.5, loc="left", color="#b00")
    for ax in row:
        ax.grid(alpha=0.3)
    return len(u_cols)


def _legend_handles(n_act):
    """Legend of the line styles per row / actuator, the limits and the shading."""
    handles = []
    for j in range(max(n_act, 1)):
        ls = LINESTYLES[j % 4]
        handles.append(Line2D([], [], color="0.3", ls=ls, label=f"s{j + 1} / u{j + 1}"))
    handles.append(Line2D([], [], color="k", lw=0.8, label="torque limits ±U_j (black, style of actuator j)"))
    for j in range(min(n_act, len(SHADES))):
        handles.append(Patch(**SHADES[j], label=f"u{j + 1} at its limit"))
    return handles
