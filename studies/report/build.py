"""Building a report: :func:`assemble` computes everything once, :func:`build_report` writes the files."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..storage import atomic_write_text
from .figures import FIGURES, build_figures
from .html import render_html
from .load import StudyResults, load_results
from .markdown import render_markdown
from .outline import document
from .tables import (
    SCORE,
    best_cells,
    comparison_table,
    failed_runs,
    metric_ranks,
    missing_notes,
    repetition_spread,
    table_columns,
)
from .verdict import verdict
from .whole_run import gap_grid_table, repetition_table, whole_run_table

REPORT_HTML = "report.html"
REPORT_MD = "report.md"


@dataclass
class Report:
    """Every number the report shows, computed once (:func:`studies.report.outline.document` lays it out)."""

    res: StudyResults
    table: pd.DataFrame
    columns: list
    best: dict
    failed: pd.DataFrame
    missing: list
    figures: list
    time_history_how: str = ""
    notes: dict = field(default_factory=dict)  # section -> list of notes
    tradeoff: pd.DataFrame | None = None
    whole_run: pd.DataFrame | None = None
    repetitions: pd.DataFrame | None = None
    gaps: pd.DataFrame | None = None
    verdict: list = field(default_factory=list)
    ranks: pd.DataFrame | None = None  # rank of each ranked variant per metric column
    spread: pd.DataFrame | None = None  # repetition spread of the mean columns, if repeated


#: The stages of writing a report, in order (what ``step`` of :func:`build_report` is called with).
STAGES = ("reading the runs", "tables", "figures", "whole-run tables and verdict", "writing report.md and .html")


def assemble(root, score=None, step=None):
    """Load a results folder, compute the tables and write the figures; the :class:`Report`.

    ``score`` overrides the spec's ``[report] score`` (:mod:`studies.report.score`); ``step`` (callable
    or None) is called with each of :data:`STAGES` but the last as it starts.
    """
    step = step or (lambda stage: None)
    step(STAGES[0])
    res = load_results(root, score)
    step(STAGES[1])
    table = comparison_table(res)
    cols = table_columns(res.runs)
    headers = [SCORE] + [c.header for c in cols]
    best = best_cells(table, headers)
    step(STAGES[2])
    figs, notes, how, tradeoff = build_figures(res, Path(root) / FIGURES)
    step(STAGES[3])
    return Report(
        res,
        table,
        cols,
        best,
        failed_runs(res),
        missing_notes(res),
        figs,
        how,
        notes,
        tradeoff,
        whole_run_table(res),
        repetition_table(res),
        gap_grid_table(res),
        verdict(res),
        metric_ranks(table, headers),
        repetition_spread(res, table, cols),
    )


def build_report(root, score=None, step=None):
    """Regenerate ``report.html``, ``report.md`` and ``figures/`` of a results folder.

    Parameters
    ----------
    root : path-like
        A results folder with ``runs.parquet`` (as written by ``servoreduce run``).
    score : str or None
        A score kind instead of the spec's ``[report] score`` (``--score``).
    step : callable or None
        Called with each of :data:`STAGES` as it starts (a progress display).

    Returns
    -------
    dict
        Paths: ``html``, ``md``, ``figures`` (list).
    """
    root = Path(root)
    rep = assemble(root, score, step)
    doc = document(rep)  # the sections, built once: both files render them
    if step is not None:
        step(STAGES[-1])
    md = root / REPORT_MD
    page = root / REPORT_HTML
    atomic_write_text(md, render_markdown(doc))
    atomic_write_text(page, render_html(doc))
    return {"html": page, "md": md, "figures": [root / FIGURES / f.file for f in rep.figures]}
