"""
A predictive strategy: ``mpc`` against per-step reductions
==========================================================

The per-step strategies (``seed``, ``qp``, ...) act on the current step alone: when the
unconstrained CTC torque leaves the box they choose which servo rows to give up *now*.
``mpc`` (:class:`reduction.mpc.MPC`) plans the torques over a preview of the reference
(``horizon`` 1.6 s by default) and starts to act before the torque would saturate, so
that both servo errors stay smaller.

This example writes a small study spec: the seed arm, its arctan path moved to
``t_center = 2.5 s`` so that 5 s of simulated time cover the whole saturation, and the
three strategies in one ``[[strategies]]`` list. ``mpc`` runs in Python (about 3 s for 10 s
of the seed case); the per-step strategies run on the compiled loop.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import studies
from studies.study import run_study

folder = Path(tempfile.mkdtemp())
spec = folder / "predictive_short.toml"
spec.write_text(
    """
name = "predictive_short"

[scenario]
system = "two_link"
trajectory = { kind = "arctan", speed = 3.0, t_center = 2.5 }
limits = 0.04
gains = { P = 25.0, D = 10.0 }
h = 0.002
duration = 5.0
initial_state = { offset = [0.004, 0.012] }   # servo errors at t = 0 (m), at rest

[[strategies]]
name = "seed"

[[strategies]]
name = "qp"

[[strategies]]
name = "mpc"
"""
)
out, runs = run_study(spec, out=folder / "out", log=lambda line: None)

# %%
# The whole-run metrics: the largest ``||s||`` after the transient (mm), each row's RMS,
# and the time ``T1`` spends at its limit. ``seed`` keeps ``s1`` and gives up ``s2``,
# ``qp`` shares the error between the rows; ``mpc``, which sees the path coming, keeps
# the worst ``||s||`` several times smaller than either, at the price of some ``s1``.

res = studies.load(out)
table = res.ok.set_index("variant")[["norm_max_late", "s1_rms", "s2_rms", "u1_time_at_limit", "wall_time"]]
table[["norm_max_late", "s1_rms", "s2_rms"]] *= 1e3
print(table.round(3).to_string())

# %%
# The time histories, each strategy in its colour of the reports: ``mpc`` (purple) puts
# ``T1`` at its limit before the per-step strategies do, and leaves the opposite limit
# earlier.

signals = res.signals()
fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), layout="constrained")
for variant, run in signals.groupby("variant"):
    t = run.index.get_level_values("t")
    colour = res.colours[variant]
    axes[0].plot(t, 1e3 * run["s1"], color=colour, label=variant)
    axes[1].plot(t, 1e3 * run["s2"], color=colour, label=variant)
    axes[2].plot(t, run["u1"], color=colour, label=variant)
for ax, title in zip(axes, ["servo error s1 (mm)", "servo error s2 (mm)", "torque T1 (N m)"], strict=True):
    ax.set(title=title, xlabel="t (s)")
axes[0].legend()
plt.show()
