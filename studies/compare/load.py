"""Opening the results folders a comparison reads: one :class:`~studies.report.StudyResults` per study.

Each folder is checked before anything is computed, and every problem is a
:class:`~dynamics.errors.SpecError` naming the file: a path that is not a
results folder (no ``runs.parquet``), a ``runs.parquet`` or ``bound.parquet``
that does not read, a ``manifest.json`` that is not a JSON object.  The source
folders are only read; with ``--filter`` the matching runs of each are copied
under ``OUT/studies/`` (:func:`studies.filters.filter_folder`, what
``report --filter`` does) and the comparison reads the copies.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from dynamics.errors import SpecError

from ..bound import BOUND
from ..filters import _matches, filter_folder, parse_filters
from ..parts import readable
from ..report.load import StudyResults, load_results
from ..storage import RUNS, read_runs

#: Columns :func:`studies.bound.gap_table` reads from ``bound.parquet``.
BOUND_COLUMNS = ("grid_key", "ise_bound", "run_ise")


@dataclass(frozen=True)
class Study:
    """One compared study (a *dataset* in benchopt's sense): its name in the comparison, folder and results."""

    name: str
    source: Path  # the folder given on the command line
    res: StudyResults


def check_out(out, dirs):
    """Refuse an output folder that is, or lies inside, one of the compared folders (they are never written).

    Raises
    ------
    SpecError
        Naming the folder.
    """
    out = Path(out).resolve()
    for d in dirs:
        d = Path(d).resolve()
        if out == d or d in out.parents:
            raise SpecError(
                f"--out {out}: inside the compared folder {d}; give a folder of its own (sources are read only)"
            )


def check_folder(root):
    """Refuse a path that is not a readable results folder, naming the file at fault.

    Raises
    ------
    SpecError
        No ``runs.parquet`` (or not a folder), or a ``bound.parquet`` that
        does not read or lacks the columns the gap needs.  (``runs.parquet``
        and ``manifest.json`` are checked as they are read.)
    """
    root = Path(root)
    if not root.is_dir():
        raise SpecError(f"{root}: not a folder; expected a results folder written by 'servoreduce run'")
    if not (root / RUNS).is_file():
        raise SpecError(f"{root}: no {RUNS} here; expected a results folder written by 'servoreduce run'")
    bound = root / BOUND
    if bound.exists():
        import pyarrow.parquet as pq

        if not readable(bound):
            raise SpecError(f"{bound}: not a readable Parquet file; rerun 'servoreduce bound {root}' to rewrite it")
        missing = [c for c in BOUND_COLUMNS if c not in pq.read_schema(bound).names]
        if missing:
            raise SpecError(f"{bound}: no column {', '.join(missing)}; expected the file 'servoreduce bound' writes")


def _slug(name):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "study"


def _names(studies):
    """Study names, unique: a name two folders share gets each folder's path after it."""
    names = [s.res.name for s in studies]
    return [f"{n} ({s.source})" if names.count(n) > 1 else n for n, s in zip(names, studies)]


def open_studies(dirs, out, filters=(), score=None):
    """The studies of ``dirs``, each filtered by ``filters``; the notes on what was left out.

    Parameters
    ----------
    dirs : sequence of path-like
        Results folders (``runs.parquet``; ``manifest.json``,
        ``bound.parquet`` and ``timeseries.parquet`` where present).
    out : path-like
        The comparison's folder: filtered copies go under ``out/studies/``.
    filters : sequence of str
        ``KEY=V1,V2`` items (:mod:`studies.filters`); a folder whose
        ``runs.parquet`` has no column ``KEY`` is refused, one where no run
        matches is left out (with a note).
    score : str or None
        A score kind of :data:`studies.report.score.SCORES` for every study;
        None: each study's own (its ``[report] score``).

    Returns
    -------
    studies : list of Study
    notes : list of str

    Raises
    ------
    SpecError
        A folder given twice, a bad folder (:func:`check_folder`, naming the
        file), a filter key a folder lacks, no run matching in any folder.
    """
    dirs = [Path(d) for d in dirs]
    seen = set()
    for d in dirs:
        check_folder(d)
        if d.resolve() in seen:
            raise SpecError(f"{d}: given twice; each results folder is one study")
        seen.add(d.resolve())
    check_out(out, dirs)
    wanted = parse_filters(filters)
    studies, notes = [], []
    for k, d in enumerate(dirs):
        root = d
        if wanted:
            runs = read_runs(d / RUNS)
            for key in wanted:
                if key not in runs:
                    raise SpecError(
                        f"--filter {key}: {d / RUNS} has no such column; expected one of {sorted(runs.columns)}"
                    )
            keep = runs.apply(lambda r: all(_matches(r[c], v) for c, v in wanted.items()), axis=1)
            if not keep.any():
                notes.append(f"{d}: no run matches {'; '.join(filters)}, so the study is left out.")
                continue
            root = filter_folder(d, Path(out) / "studies" / f"{k + 1}_{_slug(d.name)}", filters)
        studies.append(Study(d.name, d, load_results(root, score=score)))
    if not studies:
        raise SpecError(f"--filter {'; '.join(filters)}: matches no run in any of the {len(dirs)} folders")
    return [Study(n, s.source, s.res) for n, s in zip(_names(studies), studies)], notes
