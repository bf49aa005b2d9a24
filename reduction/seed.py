"""The paper's cases B and C as strategies: ``none`` and ``seed``."""

from __future__ import annotations

from .base import Reduction, ReductionStrategy, ServoTask
from .kernel_call import IGNORE, SEED, KernelCall, declared_by


class IgnoreLimits(ReductionStrategy):
    """Ignore the limits: the controller commands ``u*``, the actuator clips.

    The paper's case B.  ``handles_limits = False``: the core never calls it.
    """

    name = "none"
    handles_limits = False

    def reduce(self, task: ServoTask) -> Reduction:
        return Reduction.keep_all(task.l)

    def kernel(self, l):
        """:data:`~reduction.kernel_call.IGNORE` (the loop never asks it to reduce)."""
        return KernelCall(IGNORE) if declared_by(self, IgnoreLimits) else None


class SeedClampPriority(ReductionStrategy):
    """The seed's algorithm: clamp saturated torques, keep rows by priority.

    Every free input whose trial torque ``u_trial`` leaves ``[lower, upper]``
    is held at the bound it crossed (inputs held in earlier rounds stay
    held); with ``l_c`` free inputs left, ``S`` keeps the first ``l_c`` servo
    rows of ``task.priority``:  ``phi_sc = [phi_s[p_1], ..., phi_s[p_lc]]``.
    The core re-solves and calls again while a free torque still exceeds its
    bound (the paper's case C).
    """

    name = "seed"

    def reduce(self, task: ServoTask) -> Reduction:
        held, values = task.clamped()
        l_c = int((~held).sum())
        return Reduction.keep_rows(held, values, task.priority[:l_c], task.l)

    def kernel(self, l):
        """:data:`~reduction.kernel_call.SEED`."""
        return KernelCall(SEED) if declared_by(self, SeedClampPriority) else None
