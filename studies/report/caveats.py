"""What the report must say about its own numbers: the headline, and when a ranking does not mean much.

* :func:`headline`: the report's first line (who ranks first, by which score, by how much);
* :func:`spread_warnings`: ranked neighbours whose scores differ by less than the repetition spread;
* :func:`saturation_warnings`: an actuator at its limit more than :data:`SATURATED` of the time in
  every ranked variant (the study compares saturated runs);
* :func:`rank_contrast`: the comparison table and the whole-run table ordering variants differently,
  and why (they rank by different scores).

All pure: they read the tables :func:`studies.report.build.assemble` computed.
"""

from __future__ import annotations

import numpy as np

from .score import SCORE
from .values import fmt, same, tie_text

#: Fraction of the time at the limit above which an actuator counts as saturated, for every variant.
SATURATED = 0.5
#: At most this many pairs are named in one sentence.
MAX_PAIRS = 4


def _ranked(table):
    """The comparison table's ranked variants (references left out), in rank order."""
    return table[table["rank"].notna()]


def spread_warnings(table, spread):
    """A sentence per comparison-table score margin inside the repetition spread; empty without repetitions.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`studies.report.tables.comparison_table`'s result.
    spread : pandas.DataFrame or None
        :func:`studies.report.tables.repetition_spread`'s result.

    Returns
    -------
    list of str
        ``Margin inside the noise: `a` (4.1 ± 0.3) and `b` (4.3 ± 0.2) ...``; one sentence at most.
    """
    if spread is None or SCORE not in spread:
        return []
    ranked = _ranked(table)
    pairs = []
    for a, b in zip(ranked.index, ranked.index[1:]):
        va, vb = ranked.loc[a, SCORE], ranked.loc[b, SCORE]
        sd = np.nanmax([spread[SCORE].get(a, np.nan), spread[SCORE].get(b, np.nan)] + [-np.inf])
        if np.isfinite(sd) and not same(va, vb) and abs(vb - va) <= sd:
            pairs.append(f"`{a}` ({fmt(va)}) and `{b}` ({fmt(vb)}, margin {fmt(abs(vb - va))} <= ± {fmt(sd)})")
    if not pairs:
        return []
    more = f" and {len(pairs) - MAX_PAIRS} more pairs" if len(pairs) > MAX_PAIRS else ""
    return [
        "Margins inside the noise: the scores of " + "; ".join(pairs[:MAX_PAIRS]) + more + " differ by less than "
        "their repetition spread (the sd over the noise seeds): the seeds do not separate them, and their ranks "
        "are not established."
    ]


def _limit_fractions(runs, j):
    """Each run's fraction of the time with ``|u_j|`` at its limit (NaN where not stored)."""
    if f"u{j}_saturated_fraction" in runs:
        return runs[f"u{j}_saturated_fraction"].astype(float)
    if f"u{j}_time_at_limit" in runs and "steps" in runs and "h" in runs:
        return runs[f"u{j}_time_at_limit"].astype(float) / (runs["steps"].astype(float) * runs["h"].astype(float))
    return None


def saturation_warnings(res, table, threshold=SATURATED):
    """A sentence per actuator (and case) at its limit more than ``threshold`` of the time in every variant.

    The fraction is the mean over a variant's ok runs of ``u<j>_saturated_fraction``
    (or ``u<j>_time_at_limit`` over the run's duration).  In a study of
    labelled cases each case is judged alone (its ranked variants, two or
    more); otherwise the study's ranked variants.

    Returns
    -------
    list of str
    """
    ranked = list(_ranked(table).index)
    ok = res.ok[res.ok["variant"].isin(ranked)]
    cases = list(dict.fromkeys(ok["label"])) if "label" in ok and ok["label"].astype(bool).any() else [None]
    out = []
    j = 1
    while (frac := _limit_fractions(ok, j)) is not None:
        for case in cases:
            rows = ok if case is None else ok[ok["label"] == case]
            mean = frac[rows.index].groupby(rows["variant"]).mean()
            if len(mean) < (1 if case is None else 2) or not mean.notna().all() or not (mean > threshold).all():
                continue
            low, high = fmt(100 * mean.min()), fmt(100 * mean.max())
            where = "" if case is None else f"in case {case}, "
            out.append(
                f"Saturation dominates: {where}u{j} is at its limit {low if low == high else f'{low}-{high}'} % of "
                f"the time in every ranked variant (above {fmt(100 * threshold)} %): the strategies are compared "
                "where the actuator can do little, and their margins say little about them elsewhere."
            )
        j += 1
    return out


def _order(ranks):
    """``{variant: rank number}`` of a rank column (text or numbers); references and the bound left out."""
    out = {}
    for v, r in ranks.items():
        try:
            out[v] = float(r)
        except (TypeError, ValueError):
            continue
    return {v: r for v, r in out.items() if np.isfinite(r)}


def rank_contrast(table, whole, score_header, whole_score):
    """The sentence saying that the comparison and whole-run tables order variants differently, and why.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`studies.report.tables.comparison_table`'s result.
    whole : pandas.DataFrame or None
        :func:`studies.report.whole_run.whole_run_table`'s result.
    score_header, whole_score : str
        What each table ranks by.

    Returns
    -------
    str or None
        None when no two variants are ordered oppositely.
    """
    if whole is None:
        return None
    a, b = _order(table["rank"]), _order(whole["rank"])
    common = [v for v in a if v in b]
    pairs = [(x, y) for i, x in enumerate(common) for y in common[i + 1 :] if (a[x] - a[y]) * (b[x] - b[y]) < 0]
    if not pairs:
        return None
    named = "; ".join(
        f"`{x}` {'before' if a[x] < a[y] else 'after'} `{y}` there, {'after' if a[x] < a[y] else 'before'} it here"
        for x, y in pairs[:MAX_PAIRS]
    )
    more = f" (and {len(pairs) - MAX_PAIRS} more pairs)" if len(pairs) > MAX_PAIRS else ""
    return (
        f"This table and the comparison table rank by different scores, so they order variants differently: "
        f"the comparison table by its score ({score_header}), this one by the {whole_score}: {named}{more}."
    )


def headline(res, table, whole=None, whole_score="", warnings=()):
    """The report's first line: who ranks first by the score, against whom, and what to mistrust.

    Returns
    -------
    str or None
        ``**In one line:** `mpc` ranks first of 9 by the score (...: 4.14 mm; next `none`, 8.02 mm, 1.93x).``
    """
    ranked = _ranked(table)
    if ranked.empty or not np.isfinite(ranked[SCORE].astype(float)).any():
        return None
    first = list(ranked.index[ranked["rank"] == ranked["rank"].min()])
    score = ranked.loc[first[0], SCORE]
    who = f"`{first[0]}` ranks" if len(first) == 1 else f"{tie_text([f'`{v}`' for v in first])} rank"
    what = res.score.header.removeprefix("score: ")
    line = f"**In one line:** {who} first of {len(ranked)} by the score ({what}: {fmt(score)}"
    rest = ranked.drop(first)
    if len(rest):
        nxt = rest.index[0]
        ratio = f", {fmt(rest.loc[nxt, SCORE] / score)}x" if score else ""
        line += f"; next `{nxt}`, {fmt(rest.loc[nxt, SCORE])}{ratio}"
    line += ")"
    if whole is not None:
        top = [v for v, r in _order(whole["rank"]).items() if r == 1]
        if top and set(top) != set(first):
            line += f"; the whole-run table, by the {whole_score}, ranks {', '.join(f'`{v}`' for v in top)} first"
    if warnings:
        line += "; caution: " + "; ".join(w.split(":")[0].lower() for w in warnings) + " (see the comparison)"
    return line + "."
