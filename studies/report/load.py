"""Loading a results folder for the report: :func:`load_results` gives a :class:`StudyResults`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from dynamics.errors import SpecError

from ..bound import gap_table, read_bound
from ..parts import BATCH_SUFFIX, batch_entries, readable
from ..spec import Scenario
from ..storage import MANIFEST, RUNS, TIMESERIES, ResultStore, read_manifest, read_runs
from .colours import STRATEGY_COLOURS as STRATEGY_COLOURS
from .colours import strategy_colour as strategy_colour
from .colours import variant_colours
from .score import Score, score_of
from .values import clean, text
from .variants import variant_names, variant_order

#: Top-level scenario fields that are run parameters (columns ``field`` or ``field.sub``).
PARAMETER_FIELDS = tuple(f for f in Scenario.model_fields if f not in ("label", "strategy", "strategy_params"))

_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h", "p"]


@dataclass(frozen=True)
class Axis:
    """A swept axis: one or more parameter columns that vary together."""

    columns: tuple
    values: tuple  # the distinct values of the first column, in plotting order
    numeric: bool
    ticks: tuple  # text of each value ("9 / 6" for a zip axis)

    @property
    def name(self):
        return " / ".join(self.columns)

    @property
    def key(self):
        """Column of :attr:`StudyResults.runs` holding each run's value on this axis."""
        return f"axis:{self.name}"

    def position(self, value):
        """x coordinate of ``value`` in plots."""
        return float(value) if self.numeric else float(self.values.index(value))


@dataclass(frozen=True)
class StudyResults:
    """A stored study prepared for the report.

    ``runs`` is ``runs.parquet`` with columns ``variant`` and one
    ``axis:<name>`` per swept axis added.
    """

    root: Path
    runs: pd.DataFrame
    manifest: dict
    variants: tuple
    axes: tuple
    colours: dict
    markers: dict
    case_parameters: tuple = ()  # parameters that differ between variants but not within one
    notes: tuple = field(default=())
    reference: tuple = ()  # variants shown for reference ([report] reference), never ranked
    baseline: str | None = None  # the variant margins are stated against ([report] baseline)
    score: Score = Score()  # what ranks the comparison table ([report] score)
    repeat_key: str | None = None  # the column the runs are repeated over (measurement.seed), if repeated
    verdict_by: str | None = None  # a run column: the verdict also per value of it ([report] verdict_by)

    @property
    def name(self):
        return self.manifest.get("study") or self.root.name

    @property
    def ok(self):
        return self.runs[self.runs["status"] == "ok"]

    def timeseries(self, run_ids):
        """Tidy time-series rows of ``run_ids`` (empty if none are stored)."""
        return ResultStore(self.root).timeseries(run_ids)

    def signals(self, run_ids=None):
        """Wide time series: one row per (run, sample), one column per stored signal, with the variant.

        Parameters
        ----------
        run_ids : sequence of str or None
            All runs if None.

        Returns
        -------
        pandas.DataFrame
            Index ``(run_id, t)`` (t in s); columns ``variant``, ``label`` and
            the signals (``s1`` m, ``u1`` N m, ``held1`` 0/1, ...).
        """
        ts = ResultStore(self.root).timeseries(run_ids)
        wide = ts.pivot_table(index=["run_id", "t"], columns="signal", values="value", aggfunc="first")
        wide.columns.name = None
        names = self.runs.set_index("run_id")[["variant", "label"]]
        return names.join(wide.reset_index("t"), how="inner").set_index("t", append=True)

    @property
    def has_timeseries(self):
        """Whether ``timeseries.parquet`` is here (a fresh clone of the repository has none: it is not committed)."""
        return (self.root / TIMESERIES).exists()


def _is_parameter(column):
    return column.split(".")[0] in PARAMETER_FIELDS


def _key_series(frame, column):
    """Hashable, comparable keys of a column (NaN/None -> None)."""
    return frame[column].map(clean).astype(object)


def find_axes(runs, group="variant", order=()):
    """Swept axes of a study.

    A parameter column is swept if it takes more than one value within at
    least one ``group``; columns whose values map one-to-one onto each other
    (a zip axis) form one :class:`Axis`.

    Parameters
    ----------
    runs : pandas.DataFrame
        ``runs.parquet`` with a ``group`` column.
    group : str
        Column naming the compared variant.
    order : sequence of str
        Preferred order of the columns (the spec's axes).

    Returns
    -------
    axes : list of Axis
    case_parameters : list of str
        Parameter columns that differ between groups but are constant within
        each (what defines a labelled case).
    """
    params = [c for c in runs.columns if _is_parameter(c)]
    keyed = {c: _key_series(runs, c).map(text) for c in params}
    varying = [c for c in params if keyed[c].nunique() > 1]
    swept = [c for c in varying if (keyed[c].groupby(runs[group]).nunique() > 1).any()]
    case_params = [c for c in varying if c not in swept]
    rank = {c: i for i, c in enumerate(order)}
    swept.sort(key=lambda c: (rank.get(c, len(rank)), params.index(c)))
    return [_axis(runs, g) for g in _zip_groups(swept, keyed)], case_params


def _zip_groups(swept, keyed):
    """The swept columns grouped: a column joins the first group whose lead it maps one-to-one onto."""
    groups = []
    for c in swept:
        for g in groups:
            lead = g[0]
            pairs = pd.DataFrame({"a": keyed[lead], "b": keyed[c]}).drop_duplicates()
            if len(pairs) == keyed[lead].nunique() == keyed[c].nunique():
                g.append(c)
                break
        else:
            groups.append([c])
    return groups


def _axis(runs, columns):
    """The :class:`Axis` of a group of columns: values of the first, sorted; ticks naming every column."""
    lead = runs[columns[0]]
    values = [clean(v) for v in pd.unique(lead)]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
    if numeric:
        values = sorted(values)
    else:
        values = sorted(values, key=lambda v: (v is None, text(v)))
    ticks = []
    for v in values:
        mask = lead.map(clean) == v
        ticks.append(" / ".join(text(runs.loc[mask, c].iloc[0]) for c in columns))
    return Axis(tuple(columns), tuple(values), numeric, tuple(ticks))


def load_results(root, score=None):
    """Read a results folder and prepare it for the report.

    Parameters
    ----------
    root : path-like
        Folder with ``runs.parquet`` (``timeseries.parquet`` and
        ``manifest.json`` are used if present).
    score : str or None
        A score kind of :data:`studies.report.score.SCORES` instead of the
        spec's ``[report] score``.

    Returns
    -------
    StudyResults

    Raises
    ------
    SpecError
        Naming the file, before anything is drawn, if ``runs.parquet`` is
        missing, unreadable or has no ``run_id`` column, if ``manifest.json``
        is not a JSON object, or if ``timeseries.parquet`` is there but
        unreadable: the report is not built without the time histories a
        reader expects, and ``servoreduce run --resume`` rebuilds the file.
        Also if ``score`` (or the spec's) is not a known score.
    """
    root = Path(root)
    runs = read_runs(root / RUNS)
    manifest = read_manifest(root / MANIFEST) if (root / MANIFEST).exists() else {}
    if (root / TIMESERIES).exists() and not readable(root / TIMESERIES):
        raise SpecError(
            f"{root / TIMESERIES}: not a readable Parquet file; rerun the study with --resume to rebuild it"
        )
    spec = manifest.get("spec") if isinstance(manifest.get("spec"), dict) else {}
    bound = read_bound(root)
    runs = gap_table(runs, bound) if bound is not None else runs.copy()
    for col, default in (("label", ""), ("message", ""), ("strategy", "none"), ("status", "ok")):
        if col not in runs:
            runs[col] = default
    runs["label"] = runs["label"].fillna("").astype(str)
    runs["message"] = runs["message"].fillna("").astype(str)
    runs["variant"] = variant_names(runs, manifest)
    variants = variant_order(runs, manifest)
    axes_spec = spec.get("axes") or {}
    order = [*(axes_spec.get("product") or {}), *(axes_spec.get("zip") or {})]
    repeated = (spec.get("repeat") or 1) > 1 and "measurement.seed" in runs  # repetitions, not an axis
    axes, case_params = find_axes(runs.drop(columns=["measurement.seed"]) if repeated else runs, "variant", order)
    for ax in axes:
        runs[ax.key] = runs[ax.columns[0]].map(clean).astype(object)
    colours = variant_colours(runs, variants)
    reference, baseline = _reference_and_baseline(runs, variants, spec.get("report") or {})
    markers = {v: _MARKERS[i % len(_MARKERS)] for i, v in enumerate(variants)}
    return StudyResults(
        root,
        runs,
        manifest,
        variants,
        tuple(axes),
        colours,
        markers,
        tuple(case_params),
        tuple(_notes(root, manifest)),
        reference,
        baseline,
        score_of(spec.get("report"), spec.get("scenario"), score),
        "measurement.seed" if repeated else None,
        (spec.get("report") or {}).get("verdict_by"),
    )


def _reference_and_baseline(runs, variants, report):
    """The reference variants (by case label or name) and the baseline (default: the ``none`` variant)."""
    wanted = set(report.get("reference") or [])
    by_label = runs.groupby("variant")["label"].first()
    reference = tuple(v for v in variants if v in wanted or by_label.get(v, "") in wanted)
    baseline = report.get("baseline")
    if baseline is None:
        none = runs.loc[runs["strategy"] == "none", "variant"]
        baseline = next((v for v in variants if v in set(none) and v not in reference), None)
    return reference, baseline if baseline in variants else None


def _notes(root, manifest):
    """What the folder lacks: a manifest, or runs not yet consolidated."""
    notes = []
    if not manifest:
        notes.append(f"No {MANIFEST}: the spec and provenance are unknown.")
    n = sum(len(list((root / "parts").glob(f"*{suffix}"))) for suffix in (".part.parquet", ".run.parquet"))
    n += sum(len(batch_entries(p) or ()) for p in (root / "parts").glob(f"*{BATCH_SUFFIX}"))
    if n:
        notes.append(f"{n} finished runs are still under parts/ (not consolidated) and are not in this report.")
    return notes
