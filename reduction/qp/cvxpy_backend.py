"""cvxpy (modelling layer) over Clarabel: a parametrized problem compiled once per size and bound pattern."""

from __future__ import annotations

import cvxpy as cp
import cvxpy.settings as cps
import numpy as np

from .base import EPS, QPBackend


class CvxpyBackend(QPBackend):
    """cvxpy: a parametrized problem built once per size and pattern of finite bounds, then re-solved.

    Only the finite bounds are constraints (cvxpy parameters must be finite;
    a large stand-in for an infinite bound makes Clarabel inaccurate).
    ``P = L^T L`` makes the objective ``1/2 ||L x - d||^2 + r^T x`` (up to a
    constant) disciplined parametrized (DPP), so cvxpy compiles it once.  For
    a definite ``P``, ``L`` is the Cholesky factor, ``d = -L^{-T} q`` and
    ``r = 0``; for a singular one, ``L = diag(sqrt(w)) V^T`` of its
    eigendecomposition and ``r`` is the part of ``q`` in the null space of
    ``P``.  (``1/2 ||L x||^2 + q^T x`` directly is badly scaled for Clarabel:
    it reports large problems unbounded.)  Only ``optimal`` is a solution; a
    ``SolverError`` is the status ``solver_error``.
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
        self._problems = {}  # (k, finite lower, finite upper) -> (problem, x, parameters)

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
        lo, up = np.isfinite(lb), np.isfinite(ub)
        key = (k, lo.tobytes(), up.tobytes())
        if key not in self._problems:
            self._problems[key] = _parametrized(k, lo, up)
        prob, x, (L, d, r, lb_par, ub_par) = self._problems[key]
        L.value, d.value, r.value = _factor(P, q)
        for par, bound, finite in ((lb_par, lb, lo), (ub_par, ub, up)):
            if par is not None:
                par.value = bound[finite]
        try:
            prob.solve(solver=self.solver, warm_start=True, tol_gap_abs=EPS, tol_gap_rel=EPS, tol_feas=EPS)
        except cp.error.SolverError:
            return None, cp.SOLVER_ERROR
        return x.value, prob.status


def _parametrized(k, lo, up):
    """The DPP problem of size ``k`` with bounds where ``lo`` / ``up`` are True.

    Parameters
    ----------
    k : int
    lo, up : ndarray of bool, shape (k,)
        Entries with a finite lower / upper bound.

    Returns
    -------
    problem : cvxpy.Problem
    x : cvxpy.Variable, shape (k,)
    parameters : tuple
        ``L`` (k, k), ``d`` (k,), ``r`` (k,), lower and upper bounds of the
        finite entries (None if there are none).
    """
    x = cp.Variable(k)
    L, d, r = cp.Parameter((k, k)), cp.Parameter(k), cp.Parameter(k)
    cons, bounds = [], []
    for finite, side in ((lo, 1), (up, -1)):
        n = int(finite.sum())
        par = cp.Parameter(n) if n else None
        if n:
            xs = x if n == k else x[np.flatnonzero(finite)]
            cons.append(xs >= par if side > 0 else xs <= par)
        bounds.append(par)
    objective = cp.Minimize(0.5 * cp.sum_squares(L @ x - d) + r @ x)
    return cp.Problem(objective, cons), x, (L, d, r, *bounds)


def _factor(P, q):
    """``L, d, r`` with ``1/2 ||L x - d||^2 + r^T x = 1/2 x^T P x + q^T x + const``.

    Parameters
    ----------
    P : ndarray, shape (k, k)
        Symmetric positive semidefinite.
    q : ndarray, shape (k,)

    Returns
    -------
    L : ndarray, shape (k, k)
        ``P = L^T L``.
    d, r : ndarray, shape (k,)
        ``r - L^T d = q`` with ``r`` in the null space of ``P`` (0 if ``P`` is definite).
    """
    k, eps = q.size, np.finfo(float).eps
    try:
        L = np.linalg.cholesky(P).T  # P = L^T L
        if np.min(np.diag(L), initial=np.inf) ** 2 > 10 * k * eps * np.max(np.abs(P), initial=0.0):
            return L, -np.linalg.solve(L.T, q), np.zeros(k)
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(P)  # singular to rounding: the null space goes to r
    keep = w > 10 * k * eps * max(w.max(initial=0.0), 0.0)
    root = np.sqrt(np.where(keep, w, 0.0))
    c = V.T @ q
    d = -np.divide(c, root, out=np.zeros_like(c), where=keep)
    return root[:, None] * V.T, d, V @ np.where(keep, 0.0, c)
