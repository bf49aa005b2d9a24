"""What ``report.md`` and ``report.html`` both say: summary, variants, axes, provenance, table cells."""

from __future__ import annotations

import shlex

import pandas as pd

from ..metrics import TRANSIENT
from .score import SCORE
from .tables import count, metric_columns, sorted_runs
from .values import clean, fmt, text
from .variants import param_columns, parameters_text

RANKING_TEXT = (
    "Aggregates are over each variant's ok runs: the mean over the sweep, and for the maxima also the worst run. "
    f"s_j RMS: over the whole run; s_j max: the largest |s_j| after the initial transient (t >= {TRANSIENT:g} s); "
    "time at limit: the fraction of steps with |u_j| = U_j; mean |u|/U: the mean utilisation of actuator j. "
    "Lower is better in every column (utilisation: lower leaves more torque headroom; clipped: the torque the "
    "actuator cut off, h sum max(|u_cmd| - U, 0)); the best value of each column is marked (among the variants "
    "whose runs all succeeded). "
    "Rank orders by the score, lowest first; scores equal as shown (or within a relative 1e-9) tie and share a "
    "rank, the next rank "
    "counting the variants ahead (1, 1, 3); a variant with failed runs "
    "after every variant whose runs all succeeded; reference runs ([report] reference, e.g. the unconstrained "
    "case) are shown last and never ranked or marked."
)
RANKS_TEXT = (
    "Each ranked variant's place on every column of the comparison table alone (1 = the lowest value as shown; "
    "values equal as shown or within a relative 1e-9 tie and share a place, as in 1, 1, 3): where a variant wins "
    "and where it loses, "
    "which one score cannot say."
)
SPREAD_TEXT = (
    "Runs are repeated over {n} measurement-noise seeds: each mean is followed by ± the repetition spread, the "
    "sample standard deviation over the seeds at a grid point, averaged over the grid points."
)
NO_AXIS = "No swept axis: every variant is one run or a set of runs with the same parameters."


def provenance(res):
    """``(what, value)`` rows of where the study comes from (empty without a manifest)."""
    m = res.manifest
    rows = []
    if not m:
        return rows
    rows.append(("spec file", m.get("spec_path", "-")))
    if m.get("command"):
        rows.append(("command", shlex.join(map(str, m["command"]))))
    rows.append(("started", m.get("started", "-")))
    rows.append(("finished", m.get("finished", "-")))
    git = m.get("git") or {}
    if git.get("commit"):
        rows.append(("git commit", f"{git['commit']}" + (" (working tree dirty)" if git.get("dirty") else "")))
    versions = m.get("versions") or {}
    if versions:
        rows.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items() if v)))
    if m.get("platform"):
        rows.append(("platform", m["platform"]))
    return rows


def provenance_frame(res):
    """:func:`provenance` as a two-column frame; None without a manifest."""
    rows = provenance(res)
    return pd.DataFrame(rows, columns=["", "value"]) if rows else None


def study_summary(res):
    """One sentence of run counts (and runs the spec expands to but that are not stored)."""
    runs = res.runs
    n_ok = int((runs["status"] == "ok").sum())
    counts = runs["status"].value_counts()
    failed = ", ".join(f"{n} {s}" for s, n in counts.items() if s != "ok")
    outcome = f", {len(runs) - n_ok} failed ({failed})" if n_ok < len(runs) else ", none failed"
    summary = f"{len(runs)} runs: {n_ok} ok" + outcome + "."
    expected = _expected_runs(res)
    if res.manifest.get("interrupted"):
        summary += " The sweep was interrupted (Ctrl-C): this report is partial; `run --resume` completes it."
    other = res.manifest.get("other_runs") or 0
    if other:
        selection = " ".join(
            [
                *(f"--set {o}" for o in res.manifest.get("overrides") or ()),
                *(f"--filter {f}" for f in res.manifest.get("filters") or ()),
            ]
        )
        summary += (
            f" The last command ({selection or 'run --resume'}) selected {res.manifest.get('selected_runs')} runs;"
            f" the other {other} were stored by earlier commands and are kept: this report covers every stored run."
        )
    elif expected is not None and expected != len(runs):
        summary += _unstored(res, expected, len(runs))
    return summary


def _filters(res):
    """The ``--filter`` s behind this folder: the run command's, then the report's (``report --filter``)."""
    m = res.manifest
    return [list(f) for f in (m.get("filters") or (), m.get("report_filters") or ()) if f]


def _unstored(res, expected, stored):
    """The sentence on the spec's runs this folder lacks: outside the ``--filter`` s, or not stored."""
    filters = _filters(res)
    selected = _selected_runs(res, filters) if filters else None
    if selected is None:
        return f" The spec expands to {expected} runs; {expected - stored} are not stored (an interrupted sweep?)."
    shown = " ".join(f"--filter {f}" for group in filters for f in group)
    outside = expected - selected
    runs = "run is" if outside == 1 else "runs are"
    out = f" The spec expands to {expected} runs; {outside} {runs} outside the filter ({shown})"
    if selected > stored:
        return out + f", and {selected - stored} of the {selected} it selects are not stored (an interrupted sweep?)."
    return out + f"; the {selected} it selects are all here."


def _selected_runs(res, filters):
    """How many of the spec's runs the ``filters`` (lists, one per command) select (None if one does not read)."""
    from ..filters import select
    from ..spec import from_manifest, parse_spec

    try:
        scenarios = parse_spec(from_manifest(res.manifest["spec"]))[1]
        for group in filters:  # each command's filters hold together
            scenarios = select(scenarios, group)
        return len(scenarios)
    except Exception:  # an old or foreign manifest, or a filter on a column only runs.parquet has
        return None


def _expected_runs(res):
    spec = res.manifest.get("spec")
    if not spec:
        return None
    from ..spec import from_manifest, parse_spec

    try:
        return len(parse_spec(from_manifest(spec))[1])
    except Exception:  # an old or foreign manifest: the count is only informative
        return None


def variant_rows(res):
    """Variant, strategy, every parameter (recorded defaults spelled out), case parameters, runs."""
    rows = []
    pcols = param_columns(res.runs)
    for v in res.variants:
        r = res.runs[res.runs["variant"] == v].iloc[0]
        case = ", ".join(f"{c}={text(r[c])}" for c in res.case_parameters)
        rows.append({
            "variant": v,
            "strategy": r["strategy"],
            "parameters": parameters_text(r, pcols, res.manifest),
            **({"case parameters": case} if res.case_parameters else {}),
            "runs": int((res.runs["variant"] == v).sum()),
        })  # fmt: skip
    return pd.DataFrame(rows)


def axes_rows(res):
    """Name, values and value count of each swept axis."""
    return pd.DataFrame([{"axis": a.name, "values": ", ".join(a.ticks), "count": len(a.values)} for a in res.axes])


def ranking_text(res):
    """What the comparison table says about its aggregates, score and ranks (and spread, if repeated)."""
    n_s = count(res.runs, r"s(\d+)_rms")
    out = f"{RANKING_TEXT} {res.score.text(n_s)}"
    if res.repeat_key:
        out += " " + SPREAD_TEXT.format(n=res.runs[res.repeat_key].nunique())
    return out


def table_display(t, columns, best_of, marker, score_header=SCORE, spread=None):
    """The comparison table ``t`` as text cells, best values wrapped by ``marker(text)``.

    ``spread`` (:func:`~studies.report.tables.repetition_spread`) adds
    ``± sd`` to the mean cells it has.
    """
    value_cols = [c.header for c in columns]
    out = pd.DataFrame(index=t.index)
    out["rank"] = ["reference" if pd.isna(r) else str(int(r)) for r in t["rank"]]
    out["runs (ok/failed)"] = [f"{o}/{f}" for o, f in zip(t["ok"], t["failed"])]
    for c in [SCORE] + value_cols:
        best = best_of.get(c, set())
        cells = [marker(fmt(val)) if v in best else fmt(val) for v, val in t[c].items()]
        if spread is not None and c in spread:
            sd = spread[c].reindex(t.index)
            cells = [f"{x} ± {fmt(d)}" if pd.notna(d) else x for x, d in zip(cells, sd)]
        out[score_header if c == SCORE else c] = cells
    out.index.name = "variant"
    return out.reset_index()


def ranks_display(ranks, score_header, table):
    """:func:`~studies.report.tables.metric_ranks` as text, with the overall rank first."""
    out = ranks.astype(int).astype(str)
    out.insert(0, "rank", table.loc[ranks.index, "rank"].astype(int).astype(str))
    out = out.rename(columns={SCORE: score_header})
    out.index.name = "variant"
    return out.reset_index()


def failed_display(rep):
    """The failed runs as text cells, each message cut to its first line (240 characters at most)."""
    f = rep.failed.copy()
    if f.empty:
        return f
    f["message"] = f["message"].map(lambda m: (m.strip().splitlines() or [""])[0][:240])
    return f.map(text) if hasattr(f, "map") else f.applymap(text)


def pareto_text(rep):
    """``Pareto front: a, b.`` of the trade-off figure; None without one."""
    if rep.tradeoff is None or not len(rep.tradeoff):
        return None
    front = [v for v, p in rep.tradeoff.iterrows() if p["pareto"]]
    return f"Pareto front: {', '.join(front) if front else '-'}."


def every_run_rows(res):
    """Every run (report order) with its grid point, status and the table's metrics in the table's units."""
    metric_cols = metric_columns(res.runs)
    rows = []
    for _, r in sorted_runs(res, res.runs).iterrows():
        row = {"run_id": r["run_id"], "variant": r["variant"]}
        if r["label"] and not r["variant"].startswith(r["label"] + ":"):
            row["label"] = r["label"]
        for a in res.axes:
            row[a.name] = a.ticks[a.values.index(clean(r[a.key]))]
        row["status"] = r["status"]
        for c in metric_cols:
            value = clean(r[c.source])
            row[c.label] = fmt(value * c.metric.scale if value is not None else None)
        rows.append(row)
    return pd.DataFrame(rows).fillna("")
