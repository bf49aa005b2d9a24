"""Comparisons across studies: ``servoreduce compare DIR [DIR ...] --out OUT``.

Several results folders (each a *study*, a dataset in benchopt's sense),
read and never written, give one comparison in ``OUT``:

* :mod:`~studies.compare.load`: :func:`open_studies` checks each folder
  (a bad one is named) and applies ``--filter`` (:mod:`studies.filters`);
* :mod:`~studies.compare.problems`: :func:`study_runs`, the runs of every
  study in one table; :func:`problem_values`, each variant's score (or gap
  to the offline optimum) on each *problem*, a (study, grid point) pair;
* :mod:`~studies.compare.ranking`: :func:`study_ranking` and
  :func:`overall_ranking`, ties within :data:`TIE` named as ties;
* :mod:`~studies.compare.profiles`: Dolan–Moré :func:`performance_ratios`,
  :func:`performance_profile` and their figure;
* :mod:`~studies.compare.explorer` with :mod:`~studies.compare.series`:
  ``explorer.html``, every run in a self-contained table explorer with
  each run's time history;
* :mod:`~studies.compare.build`: :func:`build_compare` writes
  ``compare.md``, ``compare.html``, ``explorer.html`` and ``figures/``.

Variants are matched across studies by their name
(:mod:`studies.report.variants`).
"""

from .build import COMPARE_HTML, COMPARE_MD, Comparison, build_compare, compare
from .explorer import EXPLORER_HTML, explorer_columns, explorer_page
from .load import Study, open_studies
from .problems import problem_values, study_runs
from .profiles import performance_profile, performance_ratios, profile_figure
from .ranking import TIE, competition_ranks, overall_ranking, study_ranking
from .series import decimate, run_series

__all__ = [
    "COMPARE_HTML", "COMPARE_MD", "EXPLORER_HTML", "TIE", "Comparison", "Study", "build_compare", "compare",
    "competition_ranks", "decimate", "explorer_columns", "explorer_page", "open_studies", "overall_ranking",
    "performance_profile", "performance_ratios", "problem_values", "profile_figure", "run_series",
    "study_ranking", "study_runs",
]  # fmt: skip
