"""Time histories in the manner of the seed's figure 2: which runs, and the figure of their servo errors and torques.

:func:`select_time_histories` picks the runs; :func:`time_history_figure`
groups them by grid point and draws them with
:func:`studies.report.time_panels.time_histories` (a block of panels per
grid point, variants overlaid, a zoom on the saturation window, the lanes of
:mod:`studies.report.time_lanes`).  Figures are drawn with matplotlib's
object API (:class:`matplotlib.figure.Figure`), so neither pyplot nor a
backend switch is needed and a notebook's backend is left alone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..storage import atomic_write_text
from .drawing import DPI, save_png
from .tables import count, grid_point
from .time_lanes import AT_LIMIT as AT_LIMIT
from .time_lanes import json_or_value as json_or_value
from .time_lanes import limit_of as limit_of
from .time_lanes import saturation_intervals as saturation_intervals
from .time_lanes import saturation_mask as saturation_mask
from .time_panels import Block as Block
from .time_panels import draw_time_histories as draw_time_histories
from .time_panels import time_histories, zoom_sentence

#: At most this many runs are drawn as time histories ...
MAX_TIME_HISTORIES = 12
#: ... at no more than this many grid points (a block of panels each).
MAX_POINTS = 4


# ----------------------------------------------------------------------------- which runs


def select_time_histories(res):
    """Runs drawn as time histories, and notes on what is not drawn.

    The spec's ``[report] show`` (labels or run ids, from ``manifest.json``)
    selects them; without it, every variant at one grid point: the one,
    among the points where every variant has an ok run, with the largest
    spread of the tracking error (max/min over the variants of the mean
    over rows of ``s_j RMS``).  Without swept axes, every run.  With
    repetitions (``res.repeat_key``), the runs of one noise seed (the one
    most variants ran ok at, the lowest of equals), named in ``how``.  At
    most :data:`MAX_TIME_HISTORIES` runs.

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
    elif not res.axes and res.repeat_key:
        chosen, drawn = _one_seed(_in_variant_order(res, runs), res.repeat_key)
        how = f"Every variant (the study has no swept axis).{drawn}"
    elif not res.axes:
        chosen = _in_variant_order(res, runs)
        how = "Every run (the study has no swept axis)."
    else:
        chosen, how = _most_different_point(res)
    if len(chosen) > MAX_TIME_HISTORIES:
        notes.append(f"{len(chosen)} runs selected; only the first {MAX_TIME_HISTORIES} are drawn.")
        chosen = chosen.iloc[:MAX_TIME_HISTORIES]
    return chosen, how, notes


def _in_variant_order(res, runs):
    """``runs`` sorted by the report's order of their variants (stable)."""
    order = {v: i for i, v in enumerate(res.variants)}
    return runs.iloc[np.argsort([order.get(v, len(order)) for v in runs["variant"]], kind="stable")]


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
    sel, drawn = _one_seed(ok[mask], res.repeat_key)
    sel = sel.drop_duplicates("variant")
    order = {v: i for i, v in enumerate(res.variants)}
    chosen = runs.loc[sorted(sel.index, key=lambda i: order[runs.loc[i, "variant"]])]
    text = grid_point(res, runs.loc[chosen.index[0]])
    how = (
        f"Every variant at {text}: of the grid points where every variant ran ok, the one where the "
        f"variants' tracking errors differ most (max/min of the mean s_j RMS = {math.exp(best_spread):.3g}).{drawn}"
    )
    return chosen, how


def _one_seed(sel, repeat_key):
    """The ok runs at a grid point narrowed to one noise seed (the one most variants ran ok, the lowest of equals).

    Returns the runs and a sentence naming the seed (empty without repetitions).
    """
    if not repeat_key or sel.empty:
        return sel, ""
    per_seed = sel.groupby(repeat_key)["variant"].nunique()
    seed = min(per_seed.index[per_seed == per_seed.max()])
    return sel[sel[repeat_key] == seed], (
        f" Drawn: noise seed {seed_text(seed)}, one of the {len(per_seed)} repetitions (the tables average over all)."
    )


def seed_text(value):
    """A stored seed as text (``3``, not ``3.0``)."""
    v = float(value)
    return str(int(v)) if v.is_integer() else f"{v:g}"


def _block_point(res, row):
    """The text naming a run's block: its grid point and, with repetitions, its noise seed."""
    parts = [grid_point(res, row)] if res.axes else []
    if res.repeat_key and pd.notna(row.get(res.repeat_key)):
        parts.append(f"noise seed {seed_text(row[res.repeat_key])}")
    return ", ".join(parts)


def time_history_figure(res, path):
    """Figure-2 style time histories of :func:`select_time_histories` (no file if nothing to draw).

    The runs are grouped by grid point (one block of panels each, at most
    :data:`MAX_POINTS`; one block if nothing is swept) and drawn by
    :func:`time_histories` in the report's colour of their variant.

    Returns
    -------
    chosen : pandas.DataFrame
        The runs drawn.
    how : str
    notes : list of str
    """
    chosen, how, notes = select_time_histories(res)
    chosen, ts = _with_timeseries(res, chosen, notes)
    if chosen.empty:
        return chosen, how, notes
    points = [_block_point(res, r) for _, r in chosen.iterrows()]
    chosen = chosen.assign(point=points)
    distinct = list(dict.fromkeys(points))
    if len(distinct) > MAX_POINTS:
        notes.append(
            f"The selected runs lie at {len(distinct)} grid points; only the first {MAX_POINTS} are drawn "
            f"(left out: {'; '.join(distinct[MAX_POINTS:])})."
        )
        chosen = chosen[chosen["point"].isin(distinct[:MAX_POINTS])]
    desc = res.manifest.get("description") or res.name
    blocks = time_histories(chosen, ts, path, title=desc, colours=res.colours, dpi=DPI, save=save_png)
    atomic_write_text(caption_path(path), drawn_caption(res, chosen, blocks) + "\n")
    return chosen.drop(columns="point"), how, notes


def caption_path(path):
    """Where the figure at ``path`` keeps the caption sentences of what it drew (``time_histories.txt``).

    A report built without ``timeseries.parquet`` keeps the figure and reads
    them back, so its caption stays the one written when it was drawn.
    """
    return Path(path).with_suffix(".txt")


def drawn_caption(res, chosen, blocks):
    """The caption's sentences on what the figure shows: each block's zoom and, with repetitions, the seed.

    Parameters
    ----------
    res : StudyResults
    chosen : pandas.DataFrame
        The runs drawn.
    blocks : list of Block
        As :func:`time_histories` returns them.
    """
    text = zoom_sentence(blocks)
    if res.repeat_key and res.repeat_key in chosen:
        seeds = sorted(chosen[res.repeat_key].dropna().unique())
        n = res.runs[res.repeat_key].nunique()
        which = ", ".join(seed_text(x) for x in seeds)
        text += f" Noise seed{'s' if len(seeds) > 1 else ''} drawn: {which} (of the {n} repetitions)."
    return text


def _with_timeseries(res, chosen, notes):
    """The chosen runs that have a stored time series, and their tidy rows; a note per run left out or not ok."""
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
    return chosen, ts
