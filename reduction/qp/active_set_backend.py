"""The exact primal active-set method in NumPy: the Python reference of the compiled ``qp`` kernel.

The box QP ``min 1/2 x^T P x + q^T x``, ``lb <= x <= ub``, with ``P``
positive definite, is the least-squares problem
``min 1/2 ||L^T x + L^-1 q||^2`` for the Cholesky factor ``P = L L^T``;
:func:`reduction.lsq.box_lsq` solves it by the primal active-set method the
compiled kernel (:func:`reduction.loop.compiled.lsq.box_qp`) implements:
start from the clipped unconstrained minimiser, solve the free entries with
the working set fixed, stop at the first bound on the way and add it, release
the most negative bound multiplier (``g = P x + q`` at a lower bound, ``-g``
at an upper one), until none is negative.  Exact up to round-off: no solver
tolerance.  ``tests/reduction/test_qp_active_set.py`` checks it against the
kernel, the other backends and enumeration of every active set.
"""

from __future__ import annotations

import numpy as np

from ..lsq import box_lsq
from .base import QPBackend


class ActiveSetBackend(QPBackend):
    """The box QP by :func:`reduction.lsq.box_lsq` on the Cholesky factor of ``P``.

    Status codes: ``"optimal"``; ``"not positive definite"`` (no Cholesky
    factor: the method needs a positive definite ``P``, as the kernel does);
    ``"iteration limit"`` (``10 k + 20`` iterations, as the kernel).
    """

    name = "active-set"
    STATUS = {
        "optimal": (True, "optimal"),
        "not positive definite": (False, "P is not positive definite"),
        "iteration limit": (False, "iteration limit reached"),
    }

    def solve(self, problem):
        """Solve by the primal active-set method.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : ndarray, shape (k,), or None
        code : str
        """
        P, q, lb, ub = problem.P, problem.q, problem.lb, problem.ub
        if problem.k == 0:
            return np.zeros(0), "optimal"
        try:
            L = np.linalg.cholesky(0.5 * (P + P.T))
        except np.linalg.LinAlgError:
            return None, "not positive definite"
        c = -np.linalg.solve(L, q)  # min 1/2 ||L^T x - c||^2
        x0 = np.clip(np.linalg.solve(L.T, c), lb, ub)  # the clipped unconstrained minimiser
        x, _, converged = box_lsq(L.T, c, np.ones(problem.k), lb, ub, x0)
        return x, "optimal" if converged else "iteration limit"
