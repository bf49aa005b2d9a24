"""``wls``: weighted least squares over the free inputs, ``S = B_F^T W``."""

from __future__ import annotations

import numpy as np

from dynamics.tolerances import KKT_TOL, MAX_ACTIVE_SET_ITER

from .base import Reduction, ReductionStrategy, ServoTask
from .kernel_call import WLS_AS, WLS_RED, KernelCall, declared_by


def wls_reduction(task, held, values):
    """Hold ``held`` at ``values``; ``S = B_F^T W`` (l_c, l) for the free inputs F.

    ``S r_s = 0`` is the stationarity condition of
    ``min_{u_F} ||W^(1/2) r_s(u)||^2`` for the linearized ``r_s = B (u - u*)``;
    the core enforces it on the nonlinear step.
    """
    S = task.B[:, ~held].T * task.weights[None, :]
    return Reduction(held, values, S)


class WeightedLeastSquares(ReductionStrategy):
    """Weighted least-squares reduction with torque bounds.

    Minimise ``f(u) = ||W^(1/2) B (u - u*)||^2`` (W = diag of the task's row
    weights) over the torque box, with inputs held at bounds, and reduce the
    servo constraints to ``phi_sc = B_F^T W phi_s`` over the free inputs F.

    * ``form = "redistributed"`` (redistributed pseudo-inverse): clamp every
      input that leaves its bounds, re-solve the least squares for the
      others, repeat; an input once clamped is never released.
    * ``form = "active-set"`` (Härkegård's active-set allocation): start from
      the clamped ``u*``; each iteration solves the least squares with the
      working set fixed; if the solution leaves the box, step to the first
      bound on the way and add it; otherwise compute the multipliers
      ``lam_j = -s_j g_j`` of the held inputs (``g = grad f``, ``s_j = +1`` at
      an upper, -1 at a lower bound) and release the most negative one, or
      stop when all are >= 0: the KKT point, the box optimum of ``f``.
    """

    name = "wls"
    parameters = {"form": "active-set"}
    choices = {"form": ("active-set", "redistributed")}

    def reduce(self, task: ServoTask) -> Reduction:
        if self.params["form"] == "redistributed":
            held, values = self._redistributed(task)
        else:
            held, values = self._active_set(task)
        return wls_reduction(task, held, values)

    def kernel(self, l):
        """:data:`~reduction.kernel_call.WLS_AS` or ``WLS_RED``, by ``form``."""
        if not declared_by(self, WeightedLeastSquares):
            return None
        return KernelCall(WLS_AS if self.params["form"] == "active-set" else WLS_RED)

    @staticmethod
    def _redistributed(task):
        held, values = task.clamped()
        for _ in range(task.l):
            u = task.predicted(held, values)
            new = task.violating(u, held)
            if not new.any():
                break
            values = np.where(new, np.clip(u, task.lower, task.upper), values)
            held = held | new
        return held, values

    @staticmethod
    def _active_set(task):
        lo, up = task.lower, task.upper
        fixed = task.held.copy()  # held by earlier rounds: never released
        u = np.where(fixed, task.held_values, np.clip(task.u_trial, lo, up))
        held = fixed | (u != task.u_trial)
        BWB = task.B.T @ (task.weights[:, None] * task.B)
        for _ in range(MAX_ACTIVE_SET_ITER):
            target = task.predicted(held, u)
            p = target - u
            free = ~held
            alpha, block = 1.0, -1
            for j in np.nonzero(free & (np.abs(p) > 0))[0]:
                bound = up[j] if p[j] > 0 else lo[j]
                a = (bound - u[j]) / p[j]
                if a < alpha:
                    alpha, block = a, j
            u = u + alpha * p
            if block >= 0:
                u[block] = up[block] if p[block] > 0 else lo[block]
                held[block] = True
                continue
            g = BWB @ (u - task.u_star)
            side = np.where(u >= up, 1.0, -1.0)
            lam = np.where(held & ~fixed, -side * g, np.inf)
            j = int(np.argmin(lam))
            if lam[j] >= -KKT_TOL * (1 + np.abs(g).max()):
                break
            held[j] = False
        return held, u
