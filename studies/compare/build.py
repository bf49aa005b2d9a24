"""``servoreduce compare``: :func:`build_compare` writes ``compare.md``, ``compare.html``, ``explorer.html``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..report.drawing import save_png
from ..report.html import render_html
from ..report.load import variant_colours
from ..report.markdown import render_markdown
from ..report.sections import Document
from ..storage import atomic_write_text
from .explorer import EXPLORER_HTML, write_explorer
from .load import open_studies
from .problems import problem_values, study_runs
from .profiles import performance_ratios, profile_figure
from .ranking import overall_ranking, study_ranking
from .text import overall_section, profile_section, study_sections

COMPARE_MD = "compare.md"
COMPARE_HTML = "compare.html"
#: The link to the explorer in the documents' text (Markdown; the HTML gets an anchor in its place).
EXPLORER_LINK = f"[{EXPLORER_HTML}]({EXPLORER_HTML})"


@dataclass(frozen=True)
class CompareDocument(Document):
    """The comparison as a :class:`~studies.report.sections.Document` (rendered like a study's report)."""

    @property
    def title(self):
        return f"Across studies: {self.name}"


@dataclass
class Comparison:
    """Everything the comparison shows, computed once.

    Attributes
    ----------
    studies : list of studies.compare.load.Study
    runs : pandas.DataFrame
        :func:`studies.compare.problems.study_runs` of every study, stacked.
    scores, gaps : pandas.DataFrame
        :func:`studies.compare.problems.problem_values` of the score and of the gap (empty without a bound).
    ratios, gap_ratios : pandas.DataFrame
        Their :func:`studies.compare.profiles.performance_ratios` (the gap's against the bound, 1).
    rankings : dict
        ``{study: study_ranking}``.
    overall : pandas.DataFrame
        :func:`studies.compare.ranking.overall_ranking`.
    notes : list of str
    score : str or None
        ``--score``, or None for each study's own.
    """

    studies: list
    runs: pd.DataFrame
    scores: pd.DataFrame
    gaps: pd.DataFrame
    ratios: pd.DataFrame
    gap_ratios: pd.DataFrame
    rankings: dict
    overall: pd.DataFrame
    notes: list
    score: str | None


def compare(dirs, out, filters=(), score=None):
    """Read the studies and compute the comparison (nothing is written but filtered copies under ``out``).

    Parameters
    ----------
    dirs : sequence of path-like
        Results folders, one study each.
    out : path-like
        The comparison's folder (not inside any of ``dirs``).
    filters : sequence of str
        ``KEY=V1,V2`` (:mod:`studies.filters`), applied to every folder.
    score : str or None
        A score of :data:`studies.report.score.SCORES` for every study; None: each study's own.

    Returns
    -------
    Comparison
    """
    studies, notes = open_studies(dirs, out, filters, score)
    runs = pd.concat([study_runs(s) for s in studies], ignore_index=True)
    scores = problem_values(runs, "score")
    gaps = problem_values(runs, "gap")
    rankings = {s.name: study_ranking(runs[runs["study"] == s.name]) for s in studies}
    ratios = performance_ratios(scores)
    overall = overall_ranking(rankings, ratios)
    order = [v for v in overall["variant"]] if len(overall) else list(scores.columns)
    ratios = ratios.reindex(columns=order)
    gap_ratios = performance_ratios(gaps.reindex(columns=[v for v in order if v in gaps.columns]), bound=1.0)
    return Comparison(studies, runs, scores, gaps, ratios, gap_ratios, rankings, overall, notes, score)


def _figures(cmp, out):
    """Draw the profiles into ``out/figures``; ``{kind: file}`` relative to ``out``."""
    (out / "figures").mkdir(parents=True, exist_ok=True)
    frame = cmp.runs.drop_duplicates("variant")[["variant", "strategy"]]
    colours = variant_colours(frame, list(frame["variant"]))
    files = {}
    if len(cmp.ratios) and cmp.ratios.shape[1]:
        files["score"] = "figures/profile_score.png"
        profile_figure(cmp.ratios, out / files["score"], colours, "Performance profile of the score", save_png)
    if len(cmp.gap_ratios) and cmp.gap_ratios.shape[1]:
        files["gap"] = "figures/profile_gap.png"
        profile_figure(cmp.gap_ratios, out / files["gap"], colours, "Performance profile of the gap to the bound",
                       save_png, xlabel="gap within a factor tau of the offline optimum's")  # fmt: skip
    return files


def document(cmp, out, figures):
    """The comparison as a :class:`CompareDocument` (its figures under ``out``)."""
    names = [s.name for s in cmp.studies]
    n_problems = len(cmp.scores)
    how = "`--score " + cmp.score + "` in every study" if cmp.score else "each study's own (its `[report] score`)"
    intro = (
        f"{len(names)} studies ({', '.join(f'`{n}`' for n in names)}), {len(cmp.runs)} runs, {n_problems} "
        "problems (a problem is one grid point of one study; repetitions over noise seeds are one point). "
        "Generated by `servoreduce compare` from the stored files of each folder: nothing is rerun and the "
        "folders are not written. Variants are matched across studies by their name.",
        f"Score: {how}; lower is better. Scores of different studies are never added: the profiles divide "
        "each by the best on its problem, and the overall ranking averages ranks.",
        f"Every run, to filter, sort, group and open with its time history: {EXPLORER_LINK}.",
    )
    sections = [overall_section(cmp), profile_section(cmp, "score", figures.get("score"))]
    if "gap" in figures:
        sections.append(profile_section(cmp, "gap", figures["gap"]))
    return CompareDocument(", ".join(names), intro, (*sections, *study_sections(cmp)), Path(out))


def build_compare(dirs, out, filters=(), score=None):
    """Compare the studies of ``dirs`` and write the comparison into ``out``.

    Writes ``compare.md`` (figures linked), ``compare.html`` (one
    self-contained page, figures embedded, a link to the explorer),
    ``explorer.html`` (:mod:`studies.compare.explorer`) and
    ``figures/profile_score.png`` (and ``profile_gap.png`` where a folder has
    a bound).  The source folders are only read.

    Returns
    -------
    dict
        ``md``, ``html``, ``explorer`` (paths), ``figures`` (list of paths)
        and ``comparison`` (the :class:`Comparison`).

    Raises
    ------
    SpecError
        A bad folder or file (named), a bad filter or score.
    """
    out = Path(out)
    cmp = compare(dirs, out, filters, score)
    out.mkdir(parents=True, exist_ok=True)
    figures = _figures(cmp, out)
    doc = document(cmp, out, figures)
    md, page = out / COMPARE_MD, out / COMPARE_HTML
    atomic_write_text(md, render_markdown(doc))
    anchor = f'<a href="{EXPLORER_HTML}">{EXPLORER_HTML}</a>'
    atomic_write_text(page, render_html(doc).replace(EXPLORER_LINK, anchor))
    explorer = write_explorer(cmp.studies, cmp.runs, cmp.ratios, out / EXPLORER_HTML, doc.name)
    return {"md": md, "html": page, "explorer": explorer, "figures": [out / f for f in figures.values()],
            "comparison": cmp}  # fmt: skip
