"""Strategies judged over whole runs: error norms, ISE, the gap to the offline optimum, repetitions.

The per-run metrics come from ``runs.parquet`` (:func:`studies.metrics.whole_run_metrics`,
:func:`studies.metrics.path_metrics`); the bound from ``bound.parquet``
(:mod:`studies.bound`), whose ``gap = ise / bound_ise`` ranks the strategies
when it is there.  The offline optimum is shown as a row of its own and never
ranked: it knows the future.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..metrics import LAG_WINDOW, lag_at_edge
from .values import fmt, tie_text, tie_values, ties_first
from .variants import without_label

#: (runs.parquet column, header, scale, aggregates) of the whole-run table.
WHOLE_RUN = (
    ("gap", "gap to the bound (ISE ratio)", 1.0, ("mean", "worst")),
    ("norm_max_late", "‖s‖ max (mm)", 1e3, ("mean", "worst")),
    ("norm_rms_late", "‖s‖ RMS (mm)", 1e3, ("mean",)),
    ("ise", "ISE (mm^2 s)", 1e6, ("mean",)),
    ("contour_max_late", "contour error max (mm)", 1e3, ("mean",)),
    ("lag_max_late", "lag max (ms)", 1e3, ("worst",)),
    ("u_tv", "torque variation (N m)", 1.0, ("mean",)),
)
#: Header of the whole-run table's lag column (values in ms).
LAG_HEADER = "lag max (ms) worst"
#: Label of the offline optimum's row.
BOUND_ROW = "offline optimum (bound, not ranked)"

WHOLE_RUN_TEXT = (
    "Each strategy over whole runs (after the 2 s transient for max, RMS, contour and lag): "
    "||s|| is the Euclidean norm over the servo rows, ISE = h sum_k ||s(t_k)||^2 over the whole run, "
    "the gap is a run's ISE over the offline optimum's at the same grid point (1 = as good as the bound), "
    "contour error the distance to the path, lag the time behind it (negative: ahead), torque variation "
    "sum_k |u_(k+1) - u_k| over both inputs. Means over a variant's ok runs; worst: the largest "
    "(for the lag, the largest in magnitude). Ranked by the mean gap where the study has a bound, "
    "else by the mean ||s|| RMS."
)

REPETITION_TEXT = (
    "Runs repeated over measurement-noise seeds: mean, standard deviation and range of ||s|| max "
    "after the transient (mm) over the repetitions of each variant and case."
)


def _header(header, agg, aggs):
    return header if aggs == ("mean",) else f"{header} {agg}"


def whole_run_table(res):
    """Per-variant whole-run aggregates, ranked; ``None`` when the runs carry no whole-run metric.

    Returns
    -------
    pandas.DataFrame or None
        Index: variant (rank order), then :data:`BOUND_ROW` when there is
        a bound; columns ``rank`` and one per present metric and aggregate.
        ``attrs["lag_beyond"]``: the variants whose worst lag is at the lag
        search window's edge (:func:`lag_edge_runs`), a bound and not a
        measured lag.
    """
    runs, ok = res.runs, res.ok
    present = [m for m in WHOLE_RUN if m[0] in runs and runs[m[0]].notna().any()]
    if not any(m[0] == "norm_max_late" for m in present):
        return None
    rows, beyond = [], set()
    edge = lag_edge_runs(ok)
    for v in res.variants:
        ok_v = ok[ok["variant"] == v]
        row = {"variant": v}
        for col, header, scale, aggs in present:
            vals = ok_v[col].astype(float) * scale
            for agg in aggs:
                key = _header(header, agg, aggs)
                if not vals.notna().any():
                    row[key] = np.nan
                elif agg == "mean":
                    row[key] = vals.mean()
                else:
                    worst = int(np.nanargmax(np.abs(vals.to_numpy())))
                    row[key] = vals.iloc[worst]
                    if col == "lag_max_late" and edge[vals.index[worst]]:
                        beyond.add(v)  # the worst lag is the window's edge: a bound, not a measurement
        rows.append(row)
    table = pd.DataFrame(rows).set_index("variant")
    has_gap = any(m[0] == "gap" for m in present)
    score = "gap to the bound (ISE ratio) mean" if has_gap else "‖s‖ RMS (mm)"
    shown = tie_values(table[score])
    ref = table.index.isin(getattr(res, "reference", ()))
    ranked = shown[~ref]
    table.insert(0, "rank", ["reference" if r else str(1 + int((ranked < s).sum())) for s, r in zip(shown, ref)])
    table = table.iloc[np.lexsort((shown.to_numpy(), ref))]  # references after the ranked
    if "bound_ise" in runs and runs["bound_ise"].notna().any():
        table.loc[BOUND_ROW] = _bound_row(res, table.columns)
    table.attrs["lag_beyond"] = sorted(beyond)
    return table


def whole_run_score(table):
    """What :func:`whole_run_table` ranks by, in words: the mean gap where there is one, else the mean ||s|| RMS."""
    if table is not None and "gap to the bound (ISE ratio) mean" in table.columns:
        return "mean gap to the bound (ISE ratio)"
    return "mean ‖s‖ RMS after the transient (mm)"


def _bound_row(res, columns):
    per_point = res.runs.dropna(subset=["bound_ise"]).groupby("grid_key")["bound_ise"].first()
    row = {c: np.nan for c in columns}
    row["rank"] = "-"
    for c in columns:
        if c.startswith("gap"):
            row[c] = 1.0
        elif c.startswith("ISE"):
            row[c] = per_point.mean() * 1e6
    return pd.Series(row)


GAP_GRID_TEXT = (
    "The gap of each variant at each grid point (a run's ISE over the offline optimum's there; mean over "
    "repetitions), the offline optimum's ISE (mm^2 s) and the best causal variant of the point (all of those "
    "that tie there). Marked: the smallest gap of the row. The ISE covers the whole run, the initial transient "
    "included: where "
    "no torque saturates, the gap is what the CTC law's own decay from the initial error costs against torques "
    "that use the whole box from the first step."
)


def gap_grid_table(res):
    """Gap ``ise / bound_ise`` per grid point (rows) and variant (columns); ``None`` without a bound.

    Returns
    -------
    pandas.DataFrame or None
        Index: a label of the grid point (its case label and axis values,
        e.g. ``limits=0.02, trajectory.speed=3``); columns ``bound ISE
        (mm^2 s)``, ``best`` (the variant of smallest gap as shown; variants
        that tie there: ``tie: qp, wls (2)``, ``tie: none, seed, row-drop, ...
        (9)``, their cells marked) and one per variant.
    """
    ok = res.ok
    if "gap" not in ok or not ok["gap"].notna().any() or "grid_key" not in ok:
        return None
    columns = [c for ax in res.axes for c in ax.columns if c != "measurement.seed"]
    order = [c for c in ["label", *columns] if c in ok]
    frame = ok.dropna(subset=["gap"]).sort_values(order)
    label = frame["label"].astype(str) if "label" in frame else pd.Series("", index=frame.index)
    point = (
        label.where(label == "", label + ", ")
        + frame[columns].apply(lambda r: ", ".join(f"{c}={fmt(v)}" for c, v in r.items()), axis=1)
        if columns
        else label
    )
    point = point.str.rstrip(", ").replace("", "all")
    # in a study of labelled cases the variant carries the label; the column is the strategy part
    name = [without_label(v, lab) for v, lab in zip(frame["variant"], label)]
    frame = frame.assign(_point=point.to_numpy(), _name=name)
    names = list(dict.fromkeys(n for v in res.variants for n in frame.loc[frame["variant"] == v, "_name"]))
    rows = []
    for text, g in frame.groupby("_point", sort=False):  # repetitions of a point: their mean
        gaps = g.groupby("_name")["gap"].mean()
        row = {"grid point": text, "bound ISE (mm^2 s)": float(g["bound_ise"].mean()) * 1e6}
        tied = ties_first(gaps.reindex([n for n in names if n in gaps.index]))
        row["best"] = tie_text(tied)
        row.update({n: gaps.get(n, np.nan) for n in names})
        rows.append(row)
    return pd.DataFrame(rows).set_index("grid point")


def gap_display(table, bold=True):
    """:func:`gap_grid_table` as text, the row's smallest gap in ``**bold**`` (Markdown) if ``bold``.

    Returns
    -------
    frame : pandas.DataFrame
        Text cells, the grid point as the first column.
    best : list of (int, str)
        ``(row position, column)`` of each row's smallest gap.
    """
    variants = [c for c in table.columns if c not in ("bound ISE (mm^2 s)", "best")]
    out = table.copy().astype(object)
    best = []
    for i, (idx, row) in enumerate(table.iterrows()):
        for c in ["bound ISE (mm^2 s)", *variants]:
            out.loc[idx, c] = fmt(row[c])
        for v in ties_first(row[variants].astype(float)):
            best.append((i, v))
            if bold:
                out.loc[idx, v] = f"**{out.loc[idx, v]}**"
    return out.reset_index(), best


def repetition_table(res, metric="norm_max_late", scale=1e3):
    """Mean, standard deviation and range of ``metric`` over repetitions (measurement-noise seeds).

    Returns
    -------
    pandas.DataFrame or None
        One row per variant and grid point with more than one repetition:
        ``variant``, ``case``, ``n``, ``mean``, ``std``, ``min``, ``max``
        (``metric`` times ``scale``); ``None`` when nothing is repeated.
    """
    runs = res.ok
    seed = "measurement.seed"
    if seed not in runs or metric not in runs or runs[seed].nunique() < 2:
        return None
    params = [
        c for c in runs.columns if c.startswith(("limits", "trajectory.", "gains.", "h", "measurement.", "plant."))
    ]
    keys = ["variant", "label"] + [c for c in params if c != seed and c in runs]
    frame = runs.assign(_v=runs[metric].astype(float) * scale)
    frame[keys] = frame[keys].astype(str)
    rows = []
    for key, g in frame.groupby(keys, sort=False):
        if len(g) < 2:
            continue
        v = g["_v"]
        rows.append(
            {
                "variant": key[0],
                "case": key[1],
                "n": len(g),
                "mean": v.mean(),
                "std": v.std(ddof=1),
                "min": v.min(),
                "max": v.max(),
            }
        )
    return pd.DataFrame(rows) if rows else None


def lag_edge_runs(runs, window=LAG_WINDOW):
    """Which runs' stored ``lag_max_late`` is no measurement: the nearest path point was at the window's edge.

    A run is at the edge where it counts edge samples (``lag_edge_late`` > 0,
    runs stored since that column exists) or where its stored lag equals
    the window's edge, ``window[0]`` behind or ``-window[1]`` ahead (s, in
    whole steps of the run's ``h`` where stored), within
    :data:`studies.metrics.LAG_EDGE_TOL` (the runs stored before).

    Returns
    -------
    pandas.Series of bool
        Index of ``runs``; all False without a ``lag_max_late`` column.
    """
    if "lag_max_late" not in runs:
        return pd.Series(False, index=runs.index)
    lag = runs["lag_max_late"].astype(float).to_numpy()
    h = runs["h"].astype(float).to_numpy() if "h" in runs else np.full(len(runs), np.nan)
    steps = np.where(np.isfinite(h) & (h > 0), h, 1.0)
    behind = np.where(np.isfinite(h), np.round(window[0] / steps) * steps, window[0])
    ahead = np.where(np.isfinite(h), np.round(window[1] / steps) * steps, window[1])
    edge = lag_at_edge(lag, behind, ahead)
    if "lag_edge_late" in runs:
        edge |= runs["lag_edge_late"].fillna(0).astype(float).to_numpy() > 0
    return pd.Series(edge, index=runs.index)


def _beyond(v):
    """The text of a lag cell (ms) at the search window's edge: ``beyond -1000``."""
    return f"beyond {v:+.0f}"


def display(table, window=LAG_WINDOW):
    """``table`` with numbers as the report shows them (3 significant digits) and the variant as a column.

    A worst lag (:data:`LAG_HEADER`, ms) at the lag search window's edge
    (``table.attrs["lag_beyond"]``, or equal to ``window``'s edge) is shown as
    ``beyond -1000`` (the lag is at least that large; ``beyond the window`` where
    the run counts edge samples but stores another value), never as a measured value.
    """
    out = table.copy()
    beyond = set(table.attrs.get("lag_beyond", ()))
    for c in out.columns:
        if c == LAG_HEADER:
            ms = out[c].astype(float)
            at = lag_at_edge(ms / 1e3, window[0], window[1])
            out[c] = [
                _beyond(v) if a else "beyond the window" if v_ in beyond and np.isfinite(v) else fmt(v)
                for v, a, v_ in zip(ms, at, out.index)
            ]
        elif c not in ("rank", "variant", "case", "n"):
            out[c] = out[c].map(fmt)
    return out.reset_index() if out.index.name == "variant" else out


def lag_note(res, window=LAG_WINDOW):
    """The whole-run section's sentence on lags at the search window's edge; None if no ok run has one."""
    ok = res.ok
    edge = lag_edge_runs(ok, window)
    if not edge.any():
        return None
    per = ok.loc[edge, "variant"].value_counts()
    names = ", ".join(f"{v} {per[v]} of {int((ok['variant'] == v).sum())}" for v in res.variants if v in per.index)
    return (
        f"Lag: in {int(edge.sum())} of {len(ok)} ok runs ({names}) the nearest path point lies at the edge of the "
        f"lag search window ({window[0]:g} s behind, {window[1]:g} s ahead; studies.metrics.LAG_WINDOW): the lag "
        f"there is at least that large, not measured. A worst lag at the edge is shown as "
        f'"{_beyond(-window[1] * 1e3)}" or "{_beyond(window[0] * 1e3)}" (ms).'
    )
