"""Comparison reports of a stored study: ``report.html`` and ``report.md``.

Everything here reads the results folder alone (``runs.parquet``,
``timeseries.parquet``, ``manifest.json``); nothing is rerun, and no
installed strategy is asked for anything.  The steps, one module each:

* :mod:`~studies.report.load`: :func:`load_results`, a :class:`StudyResults`
  (the run rows, their variants and swept axes);
* :mod:`~studies.report.variants`: the name of each variant, from the stored
  parameters and the defaults the manifest records;
* :mod:`~studies.report.tables`: :func:`comparison_table`, :func:`failed_runs`,
  :func:`missing_notes` (pure);
* :mod:`~studies.report.figures` (with :mod:`~studies.report.tradeoff`,
  :mod:`~studies.report.time_histories` over
  :mod:`~studies.report.time_panels` and :mod:`~studies.report.time_lanes`,
  and :mod:`~studies.report.drawing`): :func:`build_figures` writes
  ``figures/*.png``;
* :mod:`~studies.report.caveats`: the headline and the warnings on what the
  numbers cannot say (margins inside the noise, saturation, tables that rank
  by different scores);
* :mod:`~studies.report.outline`: :func:`document`, the report as a
  :class:`Document`, a list of :class:`Section` s (id, title, paragraphs,
  tables, items, notes, figures, folded blocks; :mod:`~studies.report.sections`)
  built once from the numbers, with the texts of :mod:`~studies.report.content`;
* :mod:`~studies.report.markdown`, :mod:`~studies.report.html`:
  :func:`render_markdown`, :func:`render_html` (pure, text): two renderings
  of the same document, so ``report.md`` and ``report.html`` cannot differ in
  sections, order, text or table cells;
* :mod:`~studies.report.build`: :func:`build_report` chains them and writes
  both files.

Figures are palette PNGs without metadata, so an unchanged study gives
byte-identical reports.  They are drawn with matplotlib's object API:
importing this package switches no matplotlib backend.

Vocabulary
----------
variant
    What the report compares: the strategy name with the parameters that
    set it apart (``qp[backend=clarabel]``); in a study of labelled cases,
    the case label in front (``C: seed``).  One colour per variant, shared by
    every figure.  See :mod:`studies.report.variants`.
swept axis
    A run parameter (not a metric, not the strategy) that takes more than
    one value within some variant.  Parameters that vary together (a
    ``zip`` axis) form one axis (``gains.P / gains.D``).
grid point
    One combination of values of the swept axes.
"""

from .build import REPORT_HTML, REPORT_MD, Report, assemble, build_report
from .caveats import headline, rank_contrast, saturation_warnings, spread_warnings
from .drawing import DPI, save_png
from .figures import FIGURE_PREFIXES, FIGURES, Figure, build_figures, heatmap_figure, metric_axis_figure
from .html import render_html
from .load import PARAMETER_FIELDS, Axis, StudyResults, find_axes, load_results
from .markdown import comparison_markdown, render_markdown
from .outline import document
from .sections import Details, Document, FigureRef, Section, Table
from .spec_toml import spec_toml
from .tables import (
    METRICS,
    SCORE,
    Metric,
    TableColumn,
    best_cells,
    comparison_table,
    failed_runs,
    grid_point,
    missing_notes,
    table_columns,
)
from .time_histories import (
    MAX_POINTS,
    MAX_TIME_HISTORIES,
    draw_time_histories,
    select_time_histories,
    time_histories,
    time_history_figure,
)
from .tradeoff import pareto_figure, pareto_front, tradeoff_points
from .values import fmt
from .variants import recorded_defaults, strategy_variant, variant_names
from .verdict import verdict
from .whole_run import BOUND_ROW, gap_display, gap_grid_table, lag_edge_runs, repetition_table, whole_run_table

__all__ = [
    "BOUND_ROW",
    "headline", "lag_edge_runs", "rank_contrast", "saturation_warnings", "spread_warnings",
    "gap_display",
    "gap_grid_table",
    "repetition_table",
    "verdict",
    "whole_run_table",
    "Details", "Document", "FigureRef", "Section", "Table", "document",
    "DPI", "FIGURE_PREFIXES", "FIGURES", "MAX_POINTS", "MAX_TIME_HISTORIES", "METRICS", "PARAMETER_FIELDS",
    "REPORT_HTML", "REPORT_MD", "SCORE", "Axis", "Figure", "Metric", "Report", "StudyResults", "TableColumn",
    "assemble", "best_cells", "build_figures", "build_report", "comparison_markdown", "comparison_table",
    "draw_time_histories", "failed_runs", "find_axes", "fmt", "grid_point", "heatmap_figure", "load_results",
    "metric_axis_figure", "missing_notes", "pareto_figure", "pareto_front", "recorded_defaults", "render_html",
    "render_markdown", "save_png", "select_time_histories", "spec_toml", "strategy_variant", "table_columns",
    "time_histories", "time_history_figure", "tradeoff_points", "variant_names",
]  # fmt: skip
