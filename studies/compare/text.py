"""The comparison's sections: rankings overall and per study, the performance profiles (texts and tables)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..report.sections import FigureRef, Section, Table
from ..report.values import fmt
from .profiles import profile_table
from .ranking import TIE

OVERALL_TEXT = (
    "Each study ranks its variants by its score (below); the overall rank orders the variants by their mean "
    "rank over the studies that run them (`studies`: how many). `wins`: studies where the variant ranks "
    "first; `best on`: the share of all problems where it is best (rho(1) of the profile); `solved`: the "
    "share of all problems where it has an ok run. Equal values within a relative {tie:g} share a rank, "
    "marked `(tie)`, and the next rank counts every variant ahead (1, 1, 3). `-`: the study does not run "
    "the variant."
)
STUDY_TEXT = (
    "Ranked by the score, the mean over the variant's ok runs of each run's score (mm); a variant with "
    "failed runs ranks after every variant whose runs all succeeded. Equal scores within a relative {tie:g} "
    "share a rank."
)
PROFILE_TEXT = {
    "score": (
        "Dolan–Moré performance profile of the score. On each problem (a grid point of a study) a variant's "
        "performance ratio is its score (mean over repetitions) over the best variant's there, r = score / "
        "best >= 1; its profile rho(tau) is the fraction of all {n} problems with r <= tau. rho(1) is the "
        "share of problems it is best on (tied variants all count), the height where its curve ends the "
        "share it solved (a problem where it has no ok run, because it failed or its study does not run it, "
        "counts as never within tau). A curve above another is better; read the left edge for how often a "
        "variant wins, the right for how robust it is. Ratios within {tie:g} of 1 count as 1."
    ),
    "gap": (
        "The same profile of the gap to the offline optimum (a run's ISE over the bound's at its grid point; "
        "mean over repetitions), on the {n} problems whose study has a bound. The offline optimum takes part "
        "as one more entrant with gap 1, so the ratio is the gap over min(1, the best gap there) and tau "
        "reads as 'within a factor tau of what any torque history inside the box achieves'."
    ),
}
PROFILE_CAPTION = {
    "score": "Performance profiles of the score: the fraction of problems on which each variant is within a "
    "factor tau of the best variant there (log tau axis).",
    "gap": "Performance profiles of the gap to the offline optimum: the fraction of bounded problems on which "
    "each variant's gap is within a factor tau of the bound's (log tau axis).",
}


def _rank_cells(ranks):
    """Rank texts: ``2 (tie)`` where another row shares the rank, ``reference`` for None."""
    shared = pd.Series([r for r in ranks if r is not None]).value_counts()
    return ["reference" if r is None else f"{r} (tie)" if shared.get(r, 0) > 1 else str(r) for r in ranks]


def _ties(table):
    """One sentence per shared rank: ``rank 1: a, b``."""
    ranked = table[table["rank"].notna()]
    out = []
    for r, g in ranked.groupby("rank", sort=True):
        if len(g) > 1:
            out.append(f"Tie at rank {int(r)}: {', '.join(f'`{v}`' for v in g['variant'])}.")
    return out


def overall_section(cmp):
    """The overall ranking."""
    t = cmp.overall
    if t.empty:
        return Section("overall", "Overall ranking", paragraphs=("No ranked variant has an ok run.",))
    studies = [s.name for s in cmp.studies]
    frame = pd.DataFrame(
        {
            "rank": _rank_cells(list(t["rank"])),
            "variant": t["variant"],
            "mean rank": t["mean rank"].map(fmt),
            "studies": t["studies"].astype(int).astype(str),
            "wins": t["wins"].astype(int).astype(str),
            "best on": t["best on"].map(_pct),
            "solved": t["solved"].map(_pct),
            **{f"rank in {s}": t[s].map(lambda r: "-" if r is None or r != r else str(int(r))) for s in studies},
        }
    )
    return Section(
        "overall",
        "Overall ranking",
        paragraphs=(OVERALL_TEXT.format(tie=TIE),),
        tables=(Table.of(frame, numeric=True, sortable=True, keep=2),),
        items=tuple(_ties(t)),
    )


def _pct(x):
    return "-" if x is None or not np.isfinite(x) else f"{100 * x:.0f} %"


def study_section(cmp, study):
    """One study's ranking (a subsection)."""
    t = cmp.rankings[study.name]
    res = study.res
    frame = pd.DataFrame(
        {
            "rank": _rank_cells(list(t["rank"])),
            "variant": t["variant"],
            "score (mm)": t["score"].map(fmt),
            "runs (ok/failed)": [f"{o}/{f}" for o, f in zip(t["ok"], t["failed"])],
            "grid points": t["points"].astype(str),
        }
    )
    n_s = max((int(c[1:-4]) for c in res.runs.columns if c.startswith("s") and c.endswith("_rms")
               and c[1:-4].isdigit()), default=0)  # fmt: skip
    desc = res.manifest.get("description") or ""
    about = f"`{study.source}`" + (f": {desc}" if desc else "") + f". {res.score.text(n_s)}"
    notes = [f"Reference variants (`[report] reference`), shown but not ranked: {', '.join(res.reference)}."] \
        if res.reference else []  # fmt: skip
    return Section(
        f"study-{list(cmp.rankings).index(study.name) + 1}",
        study.name,
        level=3,
        paragraphs=(about,),
        tables=(Table.of(frame, numeric=True, sortable=True, keep=2),),
        items=tuple(_ties(t)),
        notes=tuple(notes),
    )


def study_sections(cmp):
    """The ranking in each study (one subsection each), then what was left out."""
    sections = [Section("studies", "Ranking in each study", paragraphs=(STUDY_TEXT.format(tie=TIE),))]
    sections += [study_section(cmp, s) for s in cmp.studies]
    if cmp.notes:
        sections.append(Section("left-out", "Left out", items=tuple(cmp.notes)))
    return sections


def profile_section(cmp, kind, figure):
    """The performance profile of ``kind`` (``score`` or ``gap``): text, a table at a few tau, the figure."""
    ratios = cmp.ratios if kind == "score" else cmp.gap_ratios
    sid, title = (f"profile-{kind}", "Performance profile: " + ("score" if kind == "score" else "gap to the bound"))
    if not len(ratios) or not ratios.shape[1]:
        return Section(sid, title, paragraphs=("No problem to profile.",))
    table = profile_table(ratios)
    best = {(int(k), c) for c in table.columns[2:] for k in _best_rows(table[c])}
    return Section(
        sid,
        title,
        paragraphs=(PROFILE_TEXT[kind].format(n=len(ratios), tie=TIE),),
        tables=(Table.of(table, numeric=True, sortable=True, marks=best),),
        figures=(FigureRef(figure, PROFILE_CAPTION[kind]),) if figure else (),
    )


def _best_rows(column):
    """Rows holding the highest share of a profile column (text ``"42 %"``), none if all are equal."""
    vals = column.map(lambda s: float(s.rstrip(" %")) if s != "-" else -1.0)
    if vals.nunique() <= 1:
        return []
    return list(np.flatnonzero(vals.to_numpy() == vals.max()))
