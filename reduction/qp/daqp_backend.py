"""DAQP (dual active set, dense) for small QPs: the bounds are its simple bounds."""

from __future__ import annotations

import daqp
import numpy as np

from .base import EPS, QPBackend

#: DAQP's infinity (a bound beyond it is no bound).
DAQP_INF = 1e30


class DAQPBackend(QPBackend):
    """DAQP through ``daqp.solve(H, f, A, bupper, blower)``.

    ``A`` has no rows, so all ``k`` entries of ``bupper`` / ``blower`` are
    simple bounds on ``x``.  Stateless: DAQP sets up a dense problem of a few
    variables in about a microsecond.  Primal tolerance ``EPS``; a singular
    ``P`` is regularized by DAQP's proximal iterations (its default).  Only
    exit flag 1 (optimal) is a solution: 2 (soft optimal) means a soft
    constraint is violated, and none are set, so it cannot be a solution of
    the box QP.
    """

    name = "daqp"
    STATUS = {
        1: (True, "optimal"),
        2: (False, "soft optimal (a soft constraint violated)"),
        -1: (False, "primal infeasible"),
        -2: (False, "cycling"),
        -3: (False, "unbounded"),
        -4: (False, "iteration limit reached"),
        -5: (False, "nonconvex problem"),
        -6: (False, "overdetermined initial active set"),
        -7: (False, "time limit reached"),
        -8: (False, "unsupported problem"),
    }

    def solve(self, problem):
        """Solve with DAQP; the status code is its exit flag.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : ndarray, shape (k,)
        code : int
        """
        k = problem.k
        # the wrapper takes raw pointers of its memoryviews: pass C-contiguous copies
        H, f = np.ascontiguousarray(problem.P), np.ascontiguousarray(problem.q)
        ub = np.ascontiguousarray(np.minimum(problem.ub, DAQP_INF))
        lb = np.ascontiguousarray(np.maximum(problem.lb, -DAQP_INF))
        x, _, exitflag, _ = daqp.solve(H, f, np.zeros((0, k)), ub, lb, primal_tol=EPS)
        return np.array(x, dtype=float), int(exitflag)
