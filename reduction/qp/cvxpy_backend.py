"""cvxpy (modelling layer) over Clarabel: a parametrized problem compiled once per size."""

from __future__ import annotations

import cvxpy as cp
import cvxpy.settings as cps
import numpy as np

from .base import EPS, QPBackend

#: cvxpy parameters must be finite: infinite bounds become this (units of x).
BIG = 1e6


class CvxpyBackend(QPBackend):
    """cvxpy: a parametrized problem built once per size and re-solved.

    ``P = L^T L`` (eigendecomposition, negative eigenvalues of rounding set
    to 0) makes the objective ``1/2 ||L x||^2 + q^T x`` disciplined
    parametrized (DPP), so cvxpy compiles it once; a semidefinite ``P`` is
    fine.  Only ``optimal`` is a solution; a ``SolverError`` is the status
    ``solver_error``.
    """

    name = "cvxpy"
    STATUS = {
        cp.OPTIMAL: (True, "optimal"),
        cp.OPTIMAL_INACCURATE: (False, "optimal inaccurate"),
        cp.INFEASIBLE: (False, "infeasible"),
        cp.INFEASIBLE_INACCURATE: (False, "infeasible inaccurate"),
        cp.UNBOUNDED: (False, "unbounded"),
        cp.UNBOUNDED_INACCURATE: (False, "unbounded inaccurate"),
        cps.INFEASIBLE_OR_UNBOUNDED: (False, "infeasible or unbounded"),
        cp.USER_LIMIT: (False, "user limit reached"),
        cp.SOLVER_ERROR: (False, "solver error"),
    }

    def __init__(self):
        self.solver = "CLARABEL"
        self._k = None

    def solve(self, problem):
        """Solve through cvxpy; the status code is ``Problem.status``.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : ndarray, shape (k,), or None
        code : str
            A cvxpy status constant.
        """
        P, q, lb, ub, k = problem.P, problem.q, problem.lb, problem.ub, problem.k
        if self._k != k:
            self._x = cp.Variable(k)
            self._L, self._q = cp.Parameter((k, k)), cp.Parameter(k)
            self._lb, self._ub = cp.Parameter(k), cp.Parameter(k)
            objective = cp.Minimize(0.5 * cp.sum_squares(self._L @ self._x) + self._q @ self._x)
            self._prob = cp.Problem(objective, [self._x >= self._lb, self._x <= self._ub])
            self._k = k
        w, V = np.linalg.eigh(P)
        self._L.value = np.sqrt(np.maximum(w, 0.0))[:, None] * V.T  # P = L^T L
        self._q.value = q
        self._lb.value, self._ub.value = np.maximum(lb, -BIG), np.minimum(ub, BIG)
        try:
            self._prob.solve(solver=self.solver, warm_start=True, tol_gap_abs=EPS, tol_gap_rel=EPS, tol_feas=EPS)
        except cp.error.SolverError:
            return None, cp.SOLVER_ERROR
        return self._x.value, self._prob.status
