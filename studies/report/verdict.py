"""The verdict at the top of a report: which variant is best on each metric family, by how much, and where.

Every sentence is computed from ``runs.parquet`` (the ok runs): for each metric
family the variant with the best aggregate and its margin over the runner-up
(a ratio), the winner at each grid point and where it changes, and the groups
of variants whose runs are identical (to 1e-12), which no ranking separates.

Ties: values equal as the report shows them (3 significant digits,
:func:`~studies.report.values.ties_first`) tie, and a tie is never broken:
the variants are named together in report order (```qp```, ```wls``` tie
(mean 4.56 mm)), a runner-up that is a tie is "the tie of ..." and a grid
point won by a tie is "tie: `a`, `b`, `c`, ... (9)" (:func:`~studies.report.values.tie_text`).
Values also tie when they agree within a relative
:data:`~studies.report.values.REL_TIE` though their shown digits differ.

Names: a variant keeps its case label (``B: none``) unless a strategy runs
in several labelled cases (:func:`pooled_cases`); then the verdict judges
each strategy over the cases and says so.  With repetitions, a margin no
larger than the repetition spread is said to lie inside it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .score import run_scores
from .tables import count, seed_spread
from .values import fmt, tie_text, ties_first
from .variants import without_label

#: (runs.parquet column, what it measures, aggregate over runs: "mean" or "worst", scale, unit).
FAMILIES = (
    ("gap", "gap to the offline optimum (ISE ratio)", "mean", 1.0, ""),
    ("norm_rms_late", "tracking (RMS of ||s|| after the transient)", "mean", 1e3, " mm"),
    ("norm_max_late", "worst case (largest ||s|| after the transient, worst run)", "worst", 1e3, " mm"),
    ("u_tv", "torque chattering (total variation of u)", "mean", 1.0, " N m"),
)
VERDICT_TEXT = (
    "Computed from the ok runs of this folder: for each metric family the best variant (lower is better) "
    "and its margin over the runner-up, the winner at each grid point, and the variants no ranking can separate; "
    "with repetitions, each mean is followed by ± the standard deviation over the noise seeds at a grid point "
    "(averaged over the points), and a margin no larger than that spread is said to lie inside it. Values equal "
    "to the digits shown (or within a relative 1e-9) tie: tied variants are named together, "
    "never one of them as the best."
)
#: Relative difference below which two variants' runs count as identical.
SAME = 1e-12


def _aggregate(ok, column, how):
    by = ok.groupby("variant")[column]
    return (by.mean() if how == "mean" else by.max()).dropna()


def _point_keys(res):
    return [c for c in ["label", *(ax.key for ax in res.axes)] if c in res.ok]


def identical_groups(res, columns=("ise", "norm_max_late", "norm_rms_late", "u_tv", "s1_rms")):
    """Groups (tuples, two or more) of variants whose runs agree to :data:`SAME` at every grid point."""
    ok = res.ok
    cols = [c for c in columns if c in ok]
    keys = _point_keys(res)
    if not cols:
        return []
    table = ok.set_index([*keys, "variant"])[cols].astype(float).sort_index() if keys else None
    signature = {}
    present = set(ok["variant"])
    for v in (v for v in res.variants if v in present):  # a variant without an ok run has no signature
        rows = table.xs(v, level="variant") if keys else ok[ok["variant"] == v][cols].astype(float)
        if len(rows):
            signature[v] = rows
    groups, used = [], set()
    for v in signature:
        if v in used:
            continue
        same = [v] + [
            w
            for w in signature
            if w != v
            and w not in used
            and signature[w].shape == signature[v].shape
            and signature[w].index.equals(signature[v].index)
            and np.allclose(signature[w].to_numpy(), signature[v].to_numpy(), rtol=SAME, atol=0.0, equal_nan=True)
        ]
        if len(same) > 1:
            groups.append(tuple(same))
            used.update(same)
    return groups


def _winners(res, column, ok):
    """``{grid point text: best variant}`` among the runs ``ok`` by ``column`` (lower is better)."""
    keys = _point_keys(res)
    if not keys:
        return {}
    out = {}
    for point, g in ok.dropna(subset=[column]).groupby(keys, sort=True):
        point = point if isinstance(point, tuple) else (point,)
        shown = [(k.removeprefix("axis:"), v if isinstance(v, str) else fmt(v)) for k, v in zip(keys, point)]
        text = ", ".join(v if k == "label" else f"{k}={v}" for k, v in shown if v != "")
        means = g.groupby("variant")[column].mean().sort_values()
        if len(means) < 2:  # one variant at this point (a labelled case): nothing to win
            continue
        tied = ties_first(means.reindex([v for v in res.variants if v in means.index]))
        out[text or "all"] = tied[0] if len(tied) == 1 else tie_text([f"`{v}`" for v in tied])
    return out


def _code(name):
    """A variant as code; a tie as words."""
    return name if name.startswith("tie: ") else f"`{name}`"


def _strip(variant, res, label=None):
    """``variant`` without its ``"label: "`` prefix (the label of its runs if not given)."""
    if variant is None:
        return None
    if label is None:
        labels = res.ok.loc[res.ok["variant"] == variant, "label"]
        label = labels.iloc[0] if len(labels) else ""
    return without_label(variant, label)


def _with_score_and_rows(ok, res):
    """``ok`` with the report's score per run (``_score``, mm); the families with the score and each row added."""
    n_s = count(res.runs, r"s(\d+)_rms")
    if not n_s or ok.empty:
        return ok, FAMILIES
    rows = [(f"s{j}_rms", f"servo row s{j} (RMS over the run)", "mean", 1e3, " mm") for j in range(1, n_s + 1)]
    if res.score.kind == "priority":  # the score is the first priority row's column: say so there
        first = res.score.rows(n_s)[0]
        rows[first] = (rows[first][0], rows[first][1] + ", the first priority and the report's score", *rows[first][2:])
        return ok, (FAMILIES[0], *rows, *FAMILIES[1:])
    score = [("_score", f"the report's score ({res.score.kind})", "mean", 1.0, " mm")]
    return ok.assign(_score=run_scores(ok, res.score, n_s)), (FAMILIES[0], *score, *rows, *FAMILIES[1:])


def _spread(ok, column, repeat_key):
    """Per variant: sd of ``column`` over the repetitions at a grid point, mean over the points (None: no repeats)."""
    if not repeat_key or repeat_key not in ok or ok[repeat_key].nunique() < 2:
        return None
    return seed_spread(ok, ok[column].astype(float), repeat_key)


def _pm(sd, group):
    """`` ± sd`` of the variants of ``group`` where there is a spread (one value if they agree as shown)."""
    if sd is None:
        return ""
    shown = list(dict.fromkeys(fmt(sd[v]) for v in group if v in sd.index and np.isfinite(sd[v])))
    return f" ± {', '.join(shown)}" if shown else ""


def _largest_spread(sd, group):
    """The largest repetition spread of the variants of ``group`` (None without one)."""
    if sd is None:
        return None
    values = [float(sd[v]) for v in group if v in sd.index and np.isfinite(sd[v])]
    return max(values) if values else None


def _names(group, tie):
    """The variants of ``group`` as code, a tie of several formatted by ``tie`` (``"{names} tie"``)."""
    names = ", ".join(f"`{v}`" for v in group)
    return names if len(group) == 1 else tie.format(names=names)


def family_line(what, how, agg, sd=None, unit="", baseline=None):
    """The verdict's sentence on one metric family: the best (or the tie of the best), its margin, the baseline.

    Parameters
    ----------
    what, how : str
        What the family measures; ``"mean"`` or ``"worst"``.
    agg : pandas.Series
        Each variant's aggregate (lower is better), in report order: tied
        variants are named in this order.
    sd : pandas.Series or None
        Each variant's repetition spread.
    unit : str
    baseline : str or None
        A variant whose value is added where it is neither best nor runner-up.

    Returns
    -------
    str
        ``- **what**: `a` (mean 1.7), 2.79x better than the tie of `b`, `c` (4.73).``;
        ``- **what**: `b`, `c` tie (mean 4.73), ...`` where the best values tie; with ``sd``, a margin
        no larger than the larger spread of the two is said to lie inside the repetition spread.
    """
    best = ties_first(agg)
    rest = agg.drop(best)
    second = ties_first(rest)
    line = f"- **{what}**: {_names(best, '{names} tie')} ({how} {fmt(agg[best[0]])}{_pm(sd, best)}{unit})"
    if second:
        value = rest[second[0]]
        than = _names(second, "the tie of {names}")
        line += f", {fmt(value / agg[best[0]])}x better than {than} ({fmt(value)}{_pm(sd, second)}{unit})"
        noise = _largest_spread(sd, (*best, *second))
        if noise is not None and value - agg[best[0]] <= noise:
            line += (f", a margin ({fmt(value - agg[best[0]])}{unit}) inside the repetition spread (± {fmt(noise)}"
                     f"{unit}): the noise seeds do not separate them")  # fmt: skip
    if baseline in agg.index and baseline not in (*best, *second):
        line += f"; the baseline `{baseline}`: {fmt(agg[baseline])}{unit}"
    return line + "."


#: The families a verdict per value states: the tail's worst case and its RMS.
PER_VALUE = ("norm_max_late", "norm_rms_late")


def _values_in_order(res, by):
    """The values of the run column ``by``: case labels in the spec's order, others sorted."""
    if not by or by not in res.ok:
        return []
    present = list(dict.fromkeys(res.ok[by]))
    spec = (getattr(res, "manifest", None) or {}).get("spec") or {}
    cases = [c.get("label") for c in spec.get("cases") or []] if by == "label" else []
    first = [v for v in cases if v in present]
    rest = [v for v in present if v not in first]
    try:
        rest = sorted(rest)
    except TypeError:  # mixed kinds: as they come
        pass
    return first + rest


def per_value(ok, by, values, families, repeat_key=None, baseline=None):
    """The verdict's sentences on :data:`PER_VALUE` at each of ``values`` of the run column ``by``.

    Returns
    -------
    list of str
        ``- at label = 20 bit, kalman: **worst case ...**: `mpc` (worst 12.4 mm), 2.58x better than `qp` ...``
    """
    lines = []
    for value in values:
        sub = ok[ok[by] == value]
        order = list(dict.fromkeys(sub["variant"]))
        for column, what, how, scale, unit in families:
            if column not in PER_VALUE or column not in sub or not sub[column].notna().any():
                continue
            agg = _aggregate(sub, column, how) * scale
            agg = agg.reindex([v for v in order if v in agg.index])
            sd = _spread(sub, column, repeat_key) if how == "mean" else None
            line = family_line(what, how, agg, None if sd is None else sd * scale, unit, baseline)
            lines.append(f"- at {by} = {value}: {line.removeprefix('- ')}")
    return lines


def pooled_cases(res, reference=()):
    """The case labels a verdict pools: those of strategies run in more than one labelled case (empty if none).

    Where each strategy name (the variant without its label) belongs to one
    variant, the verdict keeps the variants' names, labels included
    (``B: none``, ``C: seed``); where a name stands for variants of several
    cases, it judges that strategy over the cases, named without a label.
    """
    runs = res.runs[~res.runs["variant"].isin(reference)]
    names = [_strip(v, res, lab) for v, lab in zip(runs["variant"], runs["label"])]
    per = runs.assign(_name=names).groupby("_name")["variant"].nunique()
    if not (per > 1).any():
        return []
    return list(dict.fromkeys(lab for lab in runs["label"] if lab))


def _failures(res, reference, pooled=True):
    """A sentence per compared variant with failed runs: its means cover only the runs it survived."""
    runs = res.runs[~res.runs["variant"].isin(reference)]
    if pooled:
        runs = runs.assign(variant=[_strip(v, res, lab) for v, lab in zip(runs["variant"], runs["label"])])
    out = []
    for v, g in runs.groupby("variant", sort=False):
        bad = g[g["status"] != "ok"]
        if len(bad):
            kinds = ", ".join(f"{n} {s}" for s, n in bad["status"].value_counts().items())
            out.append(f"- `{v}`: {len(bad)} of {len(g)} runs failed ({kinds}); its values above cover only the "
                       f"{len(g) - len(bad)} it finished, so they compare it where it survived.")  # fmt: skip
    return out


def verdict(res):
    """Plain sentences (Markdown) of what the study shows; empty when no run is ok.

    Returns
    -------
    list of str
    """
    reference = set(getattr(res, "reference", ()))
    ok = res.ok[~res.ok["variant"].isin(reference)]
    pooled = pooled_cases(res, reference)
    baseline = _strip(getattr(res, "baseline", None), res) if pooled else getattr(res, "baseline", None)
    ok = ok.assign(_o=ok["variant"].map({v: i for i, v in enumerate(res.variants)})).sort_values("_o", kind="stable")
    if pooled:  # a strategy run in several labelled cases is judged over them: named without the label
        ok = ok.assign(variant=[_strip(v, res, lab) for v, lab in zip(ok["variant"], ok["label"])])
    failures = _failures(res, reference, pooled)
    ok, families = _with_score_and_rows(ok, res)
    repeat_key = getattr(res, "repeat_key", None)
    by = getattr(res, "verdict_by", None)
    values = _values_in_order(res, by)
    res = SimpleNamespace(ok=ok, axes=res.axes, variants=tuple(dict.fromkeys(ok["variant"])))
    lines = []
    for column, what, how, scale, unit in families:
        if column not in ok or not ok[column].notna().any():
            continue
        agg = _aggregate(ok, column, how) * scale
        agg = agg.reindex([v for v in res.variants if v in agg.index])  # report order: the order of a tie
        sd = _spread(ok, column, repeat_key) if how == "mean" else None
        lines.append(family_line(what, how, agg, None if sd is None else sd * scale, unit, baseline))
    judge = "gap" if "gap" in ok and ok["gap"].notna().any() else "norm_rms_late"
    if judge in ok and ok[judge].notna().any():
        winners = _winners(res, judge, ok)
        if winners:
            counts = {v: list(winners.values()).count(v) for v in dict.fromkeys(winners.values())}
            top = max(counts, key=counts.get)
            others = [f"{_code(v)} at {p}" for p, v in winners.items() if v != top]
            where = f"; elsewhere {'; '.join(others[:6])}" + (" ..." if len(others) > 6 else "") if others else ""
            share = f"{counts[top]} of {len(winners)} points"
            lines.append(f"- **winner per grid point** (by {judge}): {_code(top)} at {share}{where}.")
    if values:
        lines += per_value(ok, by, values, families, repeat_key, baseline)
    lines += failures
    if pooled:
        cases = ", ".join(pooled[:6]) + (", ..." if len(pooled) > 6 else "")
        lines.append(f"- strategies are named without a case label: each is judged over the {len(pooled)} cases "
                     f"it runs in ({cases}), its runs of every case pooled.")  # fmt: skip
    for group in identical_groups(res):
        names = ", ".join(f"`{v}`" for v in group)
        lines.append(f"- {names} give identical runs (to 1e-12): no ranking separates them.")
    return lines
