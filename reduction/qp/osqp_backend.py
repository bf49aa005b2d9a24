"""OSQP (operator splitting, ADMM) through its direct API."""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from .base import EPS, QPBackend, upper_csc_pattern

_S = osqp.SolverStatus


class OSQPBackend(QPBackend):
    """OSQP: set up once per size, then ``update`` and solve.

    Constraints ``lb <= I x <= ub``; tolerances ``EPS``, solution polishing
    on, so active bounds are met exactly.  Only ``solved`` is a solution.
    """

    name = "osqp"
    STATUS = {
        _S.OSQP_SOLVED: (True, "solved"),
        _S.OSQP_SOLVED_INACCURATE: (False, "solved inaccurate"),
        _S.OSQP_PRIMAL_INFEASIBLE: (False, "primal infeasible"),
        _S.OSQP_PRIMAL_INFEASIBLE_INACCURATE: (False, "primal infeasible inaccurate"),
        _S.OSQP_DUAL_INFEASIBLE: (False, "dual infeasible"),
        _S.OSQP_DUAL_INFEASIBLE_INACCURATE: (False, "dual infeasible inaccurate"),
        _S.OSQP_MAX_ITER_REACHED: (False, "maximum iterations reached"),
        _S.OSQP_TIME_LIMIT_REACHED: (False, "run time limit reached"),
        _S.OSQP_NON_CVX: (False, "problem non convex"),
        _S.OSQP_SIGINT: (False, "interrupted"),
        _S.OSQP_UNSOLVED: (False, "unsolved"),
    }

    def __init__(self):
        self._prob, self._k = None, None

    def solve(self, problem):
        """Solve with OSQP; the status code is ``info.status_val``.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : ndarray, shape (k,)
        code : int
        """
        P, q, lb, ub, k = problem.P, problem.q, problem.lb, problem.ub, problem.k
        if self._k != k:
            self._rows, self._cols = rows, cols = upper_csc_pattern(k)
            pattern = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(k, k))
            self._prob = osqp.OSQP()
            self._prob.setup(
                pattern,
                q,
                sp.eye(k, format="csc"),
                lb,
                ub,
                eps_abs=EPS,
                eps_rel=EPS,
                polishing=True,
                verbose=False,
                max_iter=100_000,
            )
            self._k = k
        self._prob.update(Px=P[self._rows, self._cols], q=q, l=lb, u=ub)
        res = self._prob.solve(raise_error=False)
        return np.array(res.x, dtype=float), int(res.info.status_val)
