"""
A plugin strategy against ``seed``
==================================

A strategy is a class with a ``name``, a ``parameters`` dict of defaults and
``reduce(task) -> Reduction`` (:class:`reduction.ReductionStrategy`). When the
unconstrained CTC torque ``u*`` leaves the torque box, the controller hands it a
:class:`reduction.ServoTask` and solves the reduced step it returns
(:class:`reduction.Reduction`: the held inputs, their values and the selection ``S``
of the servo rows kept).

``seed`` keeps the servo rows in the order of the run's ``priority``. The strategy
below keeps the rows of *largest weight* instead, so a run that weights ``s2`` above
``s1`` keeps ``s2`` while the first torque is held at its limit.
"""

import matplotlib.pyplot as plt
import numpy as np

from dynamics import ArctanPath, PointTracking, two_link_arm
from reduction import Reduction, ReductionStrategy, RunSetup, SeedClampPriority, ServoTask, simulate


class KeepHeaviest(ReductionStrategy):
    """Clamp saturated torques; keep the servo rows of largest weight."""

    name = "keep-heaviest"
    parameters = {"clamp_margin": 0.0}  # N m kept below the bound

    def reduce(self, task: ServoTask) -> Reduction:
        held, values = task.clamped()
        new = held & ~task.held  # newly clamped: keep them a margin inside the box
        values = values - np.sign(values) * new * self.params["clamp_margin"]
        l_c = int((~held).sum())
        rows = np.argsort(-task.weights, kind="stable")[:l_c]
        return Reduction.keep_rows(held, values, rows, task.l)


# %%
# The seed arm and case C's scenario (SEED_CASES.md) as one :class:`reduction.RunSetup`
# (model, servo, initial state, step, gains, box, weights, ...), run with both
# strategies. A plugin runs on the Python loop (the compiled one has kernels for the
# built-ins only); the result says which engine ran.

arm = two_link_arm()
servo = PointTracking(arm.n, arm.point_names.index("end"), ArctanPath(speed=3.0))
q0 = np.array([0, 0, -0.33623458, -0.21667097, -0.18752428, -0.588])
setup = RunSetup(arm, servo, q0, h=0.002, duration=10.0, P=25, D=10, limits=0.04, weights=[1.0, 2.0])

runs = {"seed": simulate(setup, SeedClampPriority()), "keep-heaviest": simulate(setup, KeepHeaviest())}
late = runs["seed"].t >= 2.0
for name, res in runs.items():
    s = 1e3 * np.abs(res.servo_error[late]).max(axis=0)
    print(f"{name:14s} {res.status} ({res.engine}): max after 2 s s1 {s[0]:.2f} mm, s2 {s[1]:.2f} mm")

# %%
# ``seed`` follows the priority (``s1`` first) whatever the weights; ``keep-heaviest``
# keeps ``s2``, the heavier row, and lets ``s1`` go. Both hold ``T1`` at its limit over
# the same interval.

fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), layout="constrained")
for name, res in runs.items():
    axes[0].plot(res.t, 1e3 * res.servo_error[:, 0], label=name)
    axes[1].plot(res.t, 1e3 * res.servo_error[:, 1], label=name)
    axes[2].plot(res.t, res.u[:, 0], label=name)
for ax, title in zip(axes, ["servo error s1 (mm)", "servo error s2 (mm)", "torque T1 (N m)"], strict=True):
    ax.set(title=title, xlabel="t (s)")
axes[0].legend()
plt.show()

# %%
# Saved in a file, the same class is a plugin of the command line and of study specs:
# ``servoreduce run SPEC --plugin my_strategy.py``, or ``plugins = ["my_strategy.py"]`` in
# the spec; its ``parameters`` can then be swept like a built-in's.
