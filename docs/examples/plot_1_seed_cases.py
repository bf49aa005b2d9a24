"""
The seed cases A, B, C as a study
=================================

The paper's study is a spec that ships with the package, ``studies/seed_cases.toml``:
two homogeneous bars (0.2 kg, 0.4 m) in a horizontal plane, the end point on
``x_d = (0.4/pi) atan(3 (t - 5))``, ``y_d = -0.6 m``, ``P = 25 1/s^2``, ``D = 10 1/s``,
``h = 2 ms``, ``|T_i| <= 0.04 N m``. Its three cases are

* **A**: no limit;
* **B**: the controller ignores the limit, the actuators clip (strategy ``none``);
* **C**: ``seed``, the paper's reduction: hold the saturated torque at its limit and keep
  the first servo row, ``s1``.

:func:`studies.study.run_study` runs a spec exactly as ``servoreduce run`` does and writes a
results folder (``runs.parquet``, ``timeseries.parquet``, ``manifest.json``, the report);
:func:`studies.load` reads it back.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import studies
from studies.study import run_study

spec = Path(studies.__file__).parent / "seed_cases.toml"  # the bundled spec
out = Path(tempfile.mkdtemp()) / "seed_cases"
folder, runs = run_study(spec, out=out, log=lambda line: None)
print(runs[["label", "strategy", "status", "u1_peak", "s1_max_late", "s2_max_late"]].to_string(index=False))

# %%
# Every run's metrics are columns of ``runs.parquet`` (``s1_max_late``: the largest
# ``|s1|`` after the 2 s transient, m). Case C keeps ``s1`` as small as without a limit
# and lets the dropped row, ``s2``, grow; case B loses both.
#
# The time histories are stored too (the spec's ``[storage]``: by default ``s1..``,
# ``u1..`` and ``held1..``); :meth:`~studies.report.load.StudyResults.signals` gives them
# wide, one row per run and sample.

res = studies.load(folder)
signals = res.signals()
fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), layout="constrained")
for label, run in signals.groupby("label"):
    t = run.index.get_level_values("t")
    axes[0].plot(t, 1e3 * run["s1"], label=label)
    axes[1].plot(t, 1e3 * run["s2"], label=label)
    axes[2].plot(t, run["u1"], label=label)
for ax, title in zip(axes, ["servo error s1 (mm)", "servo error s2 (mm)", "torque T1 (N m)"], strict=True):
    ax.set(title=title, xlabel="t (s)")
axes[2].axhline(0.04, color="k", lw=0.5, ls="--")
axes[2].axhline(-0.04, color="k", lw=0.5, ls="--")
axes[0].legend(title="case")
plt.show()
