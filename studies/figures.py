"""Figures in the manner of the seed's figure 2: servo errors and torques against time."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

#: Line style of servo row / actuator j (1-based: j = 1 solid, 2 dashed, ...).
LINESTYLES = ("-", "--", ":", "-.")
#: Shading of the intervals where actuator j is at its limit.
SHADES = ({"color": "0.55", "alpha": 0.28, "lw": 0}, {"facecolor": "none", "edgecolor": "0.45", "hatch": "////", "lw": 0})
#: Relative tolerance of "at the limit" (as :func:`studies.metrics.run_metrics`).
AT_LIMIT = 1e-9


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


def _indexed(wide, prefix):
    """Columns ``prefix1, prefix2, ...`` of a wide frame in index order."""
    cols = [c for c in wide.columns if c.startswith(prefix) and c[len(prefix):].isdigit()]
    return sorted(cols, key=lambda c: int(c[len(prefix):]))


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
        ``save(fig, path)`` writes and closes the figure (the report's
        palette PNG); ``Figure.savefig`` if None.

    Notes
    -----
    Row / actuator ``j`` is drawn solid (1), dashed (2), dotted (3); the
    limits ``+-U_j`` are black lines of the same style; intervals where
    actuator ``j`` is at its limit (``|u_j| = U_j`` or held by the
    strategy) are shaded on both panels, grey for actuator 1, hatched for
    actuator 2.
    """
    k = len(runs)
    colours = colours or {}
    titles = titles or {}
    fig, axes = plt.subplots(k, 2, figsize=(11, 2.35 * k + 1.1), squeeze=False, sharex=True)
    n_act = 0
    for row, (_, run) in zip(axes, runs.iterrows()):
        rid = run["run_id"]
        ts = timeseries[timeseries["run_id"] == rid]
        wide = ts.pivot(index="t", columns="signal", values="value").sort_index()
        name = titles.get(rid) or run.get("label") or rid
        colour = colours.get(rid, "C0")
        ax_s, ax_u = row
        t = wide.index.to_numpy()
        u_cols = _indexed(wide, "u")
        n_act = max(n_act, len(u_cols))
        for j, sig in enumerate(u_cols):
            U = limit_of(run["limits"], j)
            held = wide[f"held{j + 1}"] if f"held{j + 1}" in wide else None
            for a, b in saturation_intervals(t, saturation_mask(wide[sig], U, held)):
                for ax in row:
                    ax.axvspan(a, b, **SHADES[j % len(SHADES)], zorder=0)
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
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles = []
    for j in range(max(n_act, 1)):
        ls = LINESTYLES[j % 4]
        handles.append(Line2D([], [], color="0.3", ls=ls, label=f"s{j + 1} / u{j + 1}"))
    handles.append(Line2D([], [], color="k", lw=0.8, label="torque limits ±U_j (black, style of actuator j)"))
    for j in range(min(n_act, len(SHADES))):
        handles.append(Patch(**SHADES[j], label=f"u{j + 1} at its limit"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8.5, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    height = 2.35 * k + 1.1
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1 - (0.3 / height if title else 0)))
    if save is None:
        fig.savefig(path, dpi=dpi, metadata={"Software": None})
        plt.close(fig)
    else:
        save(fig, path)
