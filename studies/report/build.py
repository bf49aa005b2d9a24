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
from .tables import SCORE, best_cells, comparison_table, failed_runs, missing_notes, table_columns
from .verdict import verdict
from .whole_run import gap_grid_table, repetition_table, whole_run_table

REPORT_HTML = "report.html"
REPORT_MD = "report.md"


@dataclass
class Report:
    """Everything the two documents show, computed once."""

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


def assemble(root):
    """Load a results folder, compute the tables and write the figures; the :class:`Report`."""
    res = load_results(root)
    table = comparison_table(res)
    cols = table_columns(res.runs)
    best = best_cells(table, [SCORE] + [c.header for c in cols])
    figs, notes, how, tradeoff = build_figures(res, Path(root) / FIGURES)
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
    )


def build_report(root):
    """Regenerate ``report.html``, ``report.md`` and ``figures/`` of a results folder.

    Parameters
    ----------
    root : path-like
        A results folder with ``runs.parquet`` (as written by ``servoreduce run``).

    Returns
    -------
    dict
        Paths: ``html``, ``md``, ``figures`` (list).
    """
    root = Path(root)
    rep = assemble(root)
    md = root / REPORT_MD
    page = root / REPORT_HTML
    atomic_write_text(md, render_markdown(rep))
    atomic_write_text(page, render_html(rep))
    return {"html": page, "md": md, "figures": [root / FIGURES / f.file for f in rep.figures]}
