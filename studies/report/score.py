"""The comparison table's score: which single number ranks the variants, and how it is read.

Servo rows are errors of different constraints (in `seed_cases`, the
pen's distance to the path and the other row), so a mean over rows adds
incomparable things.  The score is a choice of the study (``[report] score``,
``--set report.score=...`` on ``run``, ``--score`` on ``report``):

``worst_rms`` (default)
    the worst servo row's RMS error of a run, ``max_j s_j RMS`` (mm), mean
    over the variant's ok runs: no row is left behind.
``priority``
    lexicographic in the scenario's ``priority`` order: the first row's
    ``s_j RMS`` column (mean over runs) ranks, equal values as shown (3
    significant digits) are split by the next row's, and so on.  The score
    shown is the first row's.  What the seed's reduction promises.
``mean_rms``
    the mean over servo rows of ``s_j RMS`` (mm); rows count equally.
``weighted``
    ``sum_j w_j s_j RMS`` (mm) with ``[report] weights`` (one per servo row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.errors import SpecError

from .values import fmt

#: Column of the comparison table that ranks the variants (its header: :attr:`Score.header`).
SCORE = "score"
#: The score kinds, with the header of the score column.
SCORES = {
    "worst_rms": "score: worst row's s_j RMS (mm)",
    "priority": "score: s_j RMS in priority order (mm)",
    "mean_rms": "score: mean s_j RMS (mm)",
    "weighted": "score: sum w_j s_j RMS (mm)",
}
DEFAULT_SCORE = "worst_rms"

_TEXT = {
    "worst_rms": "the worst servo row's RMS error of each run, max_j s_j RMS, mean over the variant's ok runs",
    "priority": "lexicographic in the priority order {order}: the first row's s_j RMS column ranks, equal values "
    "as shown are split by the next row's; the score shown is the first row's",
    "mean_rms": "the mean over servo rows of the s_j RMS columns (rows count equally)",
    "weighted": "sum_j w_j s_j RMS with the weights w = {weights}",
}


@dataclass(frozen=True)
class Score:
    """How the comparison table ranks: ``kind`` (a key of :data:`SCORES`), weights and priority.

    ``priority`` is the 0-based servo-row order (the scenario's), ``None``
    for the natural order; ``weights`` is used by ``weighted`` only.
    ``origin`` says where the choice comes from (for the report's text).
    """

    kind: str = DEFAULT_SCORE
    weights: tuple | None = None
    priority: tuple | None = None
    origin: str = "default"

    @property
    def header(self):
        return SCORES[self.kind]

    def text(self, n_s):
        """One sentence on the score for a study with ``n_s`` servo rows."""
        order = " > ".join(f"s{j + 1}" for j in self.rows(n_s))
        how = _TEXT[self.kind].format(order=order, weights=list(self.weights or ()))
        return f"Score ({self.kind}, {self.origin}): {how}."

    def rows(self, n_s):
        """0-based servo rows in priority order."""
        order = list(self.priority) if self.priority is not None else []
        return order + [j for j in range(n_s) if j not in order]


def score_of(spec_report, scenario, override=None):
    """The :class:`Score` of a study from its spec's ``[report]`` and scenario (``override``: ``--score``)."""
    spec_report = spec_report or {}
    kind = override or spec_report.get("score") or DEFAULT_SCORE
    if kind not in SCORES:
        raise SpecError(f"score: expected one of {sorted(SCORES)}, got {kind!r}")
    origin = "--score" if override else ("[report] score" if kind != DEFAULT_SCORE else "default")
    weights = spec_report.get("weights")
    if kind == "weighted" and not weights:
        raise SpecError("report.weights: score 'weighted' needs one weight per servo row, e.g. weights = [1.0, 0.5]")
    priority = (scenario or {}).get("priority")
    return Score(kind, tuple(weights) if weights else None, tuple(priority) if priority else None, origin)


def run_scores(runs, score, n_s):
    """The score of each run (mm): what :func:`score_value` averages.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of ``runs.parquet`` (columns ``s1_rms`` ... in m).
    score : Score
    n_s : int
        Number of servo rows.

    Returns
    -------
    pandas.Series
        Index of ``runs``; the run's worst row RMS (``worst_rms``), mean row
        RMS (``mean_rms``), weighted sum (``weighted``) or first priority
        row's RMS (``priority``).
    """
    rms = 1e3 * runs[[f"s{j}_rms" for j in range(1, n_s + 1)]].astype(float)  # (runs, n_s) mm
    if score.kind == "worst_rms":
        return rms.max(axis=1, skipna=False)
    if score.kind == "mean_rms":
        return rms.mean(axis=1, skipna=False)
    if score.kind == "weighted":
        w = np.asarray(score.weights, dtype=float)
        if w.shape != (n_s,):
            raise SpecError(f"report.weights: expected {n_s} weights (one per servo row), got {len(w)}")
        return rms @ w
    return rms.iloc[:, score.rows(n_s)[0]]


def score_value(ok_v, score, n_s):
    """The score of one variant: the mean of :func:`run_scores` over its ok runs (mm); NaN without runs."""
    if ok_v.empty or n_s == 0:
        return np.nan
    return float(run_scores(ok_v, score, n_s).mean())


def rank_key(row, score, n_s, rms_headers):
    """Sort key of a comparison-table row: its score as shown, then (``priority``) the later rows as shown.

    ``rms_headers`` are the table's ``s_j RMS`` headers in row order.
    """
    keys = [_shown(row[SCORE])]
    if score.kind == "priority":
        keys += [_shown(row[rms_headers[j]]) for j in score.rows(n_s)[1:]]
    return tuple(keys)


def _shown(v):
    """A value as the table shows it (3 significant digits), missing as infinitely bad."""
    s = fmt(v)
    return np.inf if s in ("-", "inf") else float(s)
