"""
Reading results with ``studies.load``
=====================================

A results folder (``runs.parquet``, ``manifest.json``, and where present
``timeseries.parquet`` and ``bound.parquet``) reads back as DataFrames with
:func:`studies.load`. The repository commits the reference results of its bundled
studies in ``results/``; this example reads ``results/predictive`` (108 runs: every
per-step strategy, ``mpc`` and ``mpc[mode=priority]`` over four limits and three path
speeds, with the offline optimum, "the bound", of every grid point).
"""

from pathlib import Path

import matplotlib.pyplot as plt

import studies

root = Path(studies.__file__).resolve().parents[1] / "results" / "predictive"  # the checkout's
res = studies.load(root)
print(f"{len(res.runs)} runs, {len(res.ok)} ok; variants: {', '.join(res.variants)}")
print("swept axes:", [axis.columns for axis in res.axes])

# %%
# ``res.runs`` has one row per run: its parameters (``limits``, ``trajectory.speed``,
# ...), ``status`` and ``message``, every metric, the ``variant`` (the strategy with its
# non-default parameters) and, since the study has a bound, ``bound_ise`` and ``gap``
# (the run's ISE over the bound's, >= 1). The mean gap per variant ranks the strategies
# against the best the whole future allows:

gap = res.ok.groupby("variant")["gap"].agg(["mean", "max"]).sort_values("mean")
print(gap.round(2).to_string())

# %%
# Any metric against a swept axis, one line per variant (mean over the other axis):

fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
mean = res.ok.groupby(["variant", "limits"])["norm_max_late"].mean() * 1e3
for variant in res.variants:
    line = mean[variant]
    ax.plot(line.index, line.values, marker=res.markers[variant], color=res.colours[variant], label=variant)
ax.set(xlabel="torque limit (N m)", ylabel="max ||s|| after 2 s (mm)", yscale="log")
ax.legend(fontsize=7, ncol=2)
plt.show()

# %%
# The time series of the runs are in ``timeseries.parquet``, which the repository does
# not commit (it is large and regenerable; see the results policy): a fresh clone reads
# the runs table alone, and ``res.signals()`` works on a folder a study wrote, as in the
# seed-case and predictive examples. ``res.manifest`` is the provenance: the spec, the
# command line, the package versions and the git commit of the run.

print("has time series:", res.has_timeseries)
print("spec:", res.manifest["spec"]["name"], "| git commit:", res.manifest.get("git", {}).get("commit", "?"))
