"""``row-drop``: clamp saturated torques, keep a subset of the servo rows."""

from __future__ import annotations

from itertools import combinations

import numpy as np

from dynamics.errors import ParameterError
from dynamics.tolerances import COST_TIE, MAX_COND_ROWS

from .base import Reduction, ReductionStrategy, ServoTask
from .kernel_call import ROW_BEST, ROW_PRIO, KernelCall, declared_by


class RowDrop(ReductionStrategy):
    """Hold saturated torques at their bounds and keep l_c of the l servo rows.

    Like ``seed``, every free input whose trial torque leaves its bounds is
    held at the bound; with l_c free inputs, ``S`` keeps l_c rows of the
    identity.  Which rows:

    * ``mode = "priority"``: the first l_c rows of ``priority`` (the task's
      priority if the parameter is empty);
    * ``mode = "best"``: among all l-choose-l_c subsets R, the one whose
      linearized reduced step leaves the smallest weighted error in the
      dropped rows D.  With ``r(u) = B (u - u*)`` and ``u_H`` held, R's step
      solves ``B_RF du_F = -B_RH du_H``; its cost is ``sum_{d in D} w_d r_d^2``.
      Subsets with singular ``B_RF`` are skipped.
    """

    name = "row-drop"
    parameters = {"mode": "best", "priority": []}
    choices = {"mode": ("best", "priority")}

    def __init__(self, **params):
        super().__init__(**params)
        order = self.params["priority"]
        if not isinstance(order, (list, tuple)) or sorted(order) != list(range(len(order))):
            raise ParameterError("priority", f"expected a permutation of 0..{len(order) - 1}, got {order}")

    def reduce(self, task: ServoTask) -> Reduction:
        held, values = task.clamped()
        l_c = int((~held).sum())
        if self.params["mode"] == "priority":
            order = list(self.params["priority"]) or list(task.priority)
            if len(order) != task.l:
                raise ParameterError("priority", f"expected {task.l} rows, got {order}")
            return Reduction.keep_rows(held, values, order[:l_c], task.l)
        return Reduction.keep_rows(held, values, self._best_rows(task, held, values, l_c), task.l)

    def kernel(self, l):
        """:data:`~reduction.kernel_call.ROW_BEST` or ``ROW_PRIO`` with its order (None: the run's priority).

        None for a ``priority`` of another length than ``l`` (the Python
        strategy raises the error).
        """
        order = tuple(int(i) for i in self.params["priority"])
        if not declared_by(self, RowDrop) or len(order) not in (0, l):
            return None
        if self.params["mode"] == "best":
            return KernelCall(ROW_BEST)
        return KernelCall(ROW_PRIO, order=order or None)

    @staticmethod
    def _best_rows(task, held, values, l_c):
        B, free = task.B, ~held
        du_H = values[held] - task.u_star[held]
        best, best_cost = tuple(task.priority[:l_c]), np.inf
        for rows in combinations(range(task.l), l_c):
            R = list(rows)
            du = np.zeros(task.l)
            du[held] = du_H
            if l_c:
                B_RF = B[np.ix_(R, np.nonzero(free)[0])]
                if np.linalg.cond(B_RF) > MAX_COND_ROWS:
                    continue
                du[free] = np.linalg.solve(B_RF, -B[np.ix_(R, np.nonzero(held)[0])] @ du_H)
            r = B @ du
            dropped = np.setdiff1d(np.arange(task.l), R)
            cost = float(np.sum(task.weights[dropped] * r[dropped] ** 2))
            if cost < best_cost - COST_TIE:
                best, best_cost = rows, cost
        return list(best)
