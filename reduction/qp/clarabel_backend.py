"""Clarabel (interior point) through its direct API."""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from .base import EPS, QPBackend, upper_csc_pattern

_S = clarabel.SolverStatus


class ClarabelBackend(QPBackend):
    """Clarabel: ``[I; -I] x + s = [ub; -lb]``, ``s >= 0``.

    Rows of infinite bounds are left out.  The solver is set up once per size
    and pattern of finite bounds, then its data are updated.  Only ``Solved``
    is a solution.  The problem is solved in scaled units, ``x = sigma y``
    with ``sigma`` the largest finite bound and the objective divided by the
    largest diagonal entry of ``sigma^2 P``: an interior-point method's
    tolerances are absolute-ish, and a box of 0.02 N m with curvatures near
    1e-4 otherwise ends 1e-6 away from the optimum.
    """

    name = "clarabel"
    STATUS = {
        _S.Solved: (True, "solved"),
        _S.AlmostSolved: (False, "almost solved"),
        _S.PrimalInfeasible: (False, "primal infeasible"),
        _S.AlmostPrimalInfeasible: (False, "almost primal infeasible"),
        _S.DualInfeasible: (False, "dual infeasible"),
        _S.AlmostDualInfeasible: (False, "almost dual infeasible"),
        _S.MaxIterations: (False, "maximum iterations reached"),
        _S.MaxTime: (False, "time limit reached"),
        _S.NumericalError: (False, "numerical error"),
        _S.InsufficientProgress: (False, "insufficient progress"),
        _S.CallbackTerminated: (False, "terminated by a callback"),
        _S.Unsolved: (False, "unsolved"),
    }

    def __init__(self):
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = s.tol_ktratio = EPS
        self._settings = s
        self._key, self._solver = None, None

    def solve(self, problem):
        """Solve with Clarabel; the status code is a ``clarabel.SolverStatus``.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : ndarray, shape (k,)
        code : clarabel.SolverStatus
        """
        k = problem.k
        P, q, lb, ub, sigma = _scaled(problem)
        up, lo = np.isfinite(ub), np.isfinite(lb)
        rows, cols = upper_csc_pattern(k)
        b = np.concatenate([ub[up], -lb[lo]])
        key = (k, up.tobytes(), lo.tobytes())
        if self._key != key or not self._solver.is_data_update_allowed():
            I = np.eye(k)
            A = sp.csc_matrix(np.vstack([I[up], -I[lo]]))
            P_pattern = sp.csc_matrix((P[rows, cols], (rows, cols)), shape=(k, k))
            cones = [clarabel.NonnegativeConeT(b.size)] if b.size else []
            self._solver = clarabel.DefaultSolver(P_pattern, q, A, b, cones, self._settings)
            self._key = key
        else:
            self._solver.update(P=P[rows, cols], q=q, b=b)
        sol = self._solver.solve()
        return sigma * np.array(sol.x, dtype=float), sol.status


def _scaled(problem):
    """``P, q, lb, ub`` in the units ``y = x / sigma``, objective over its largest curvature.

    Returns
    -------
    P : ndarray, shape (k, k)
    q, lb, ub : ndarray, shape (k,)
    sigma : float
        The largest finite absolute bound, or 1.
    """
    bounds = np.abs(np.concatenate([problem.lb, problem.ub]))
    bounds = bounds[np.isfinite(bounds) & (bounds > 0)]
    sigma = float(bounds.max()) if bounds.size else 1.0
    P, q = sigma * sigma * problem.P, sigma * problem.q
    d = float(P.diagonal().max()) if problem.k else 0.0
    c = 1.0 / d if d > 0 else 1.0
    return c * P, c * q, problem.lb / sigma, problem.ub / sigma, sigma
