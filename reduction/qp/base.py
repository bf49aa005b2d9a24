"""The interface every QP backend implements: the box QP, its solution, the checks.

A backend solves the box-constrained quadratic program

    minimise 1/2 x^T P x + q^T x   subject to   lb <= x <= ub

with ``P`` dense (k, k), symmetric positive semidefinite, and returns a
:class:`QPSolution`.  A backend subclasses :class:`QPBackend`: it provides
``solve`` (the library call, returning ``x`` and the library's own status code)
and ``STATUS``, the one table mapping each status code to ``(ok, message)``.
:meth:`QPBackend.__call__` maps the status through that table and checks the
solution (status, finiteness, bounds, optimality conditions) before handing it
back; a failure raises :class:`~dynamics.errors.QPError`, which carries the
problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dynamics.errors import QPError

#: Requested accuracy of every backend (absolute and relative).
EPS = 1e-10

#: Accepted residuals of a returned solution, relative to ``max(1, ||x||_inf)``.
CHECK_EPS = 1e-6


@dataclass(frozen=True)
class QPProblem:
    """A box QP ``min 1/2 x^T P x + q^T x`` s.t. ``lb <= x <= ub``.

    Attributes
    ----------
    P : ndarray, shape (k, k)
        Symmetric positive semidefinite.
    q : ndarray, shape (k,)
    lb, ub : ndarray, shape (k,)
        Bounds; ``-inf`` / ``inf`` where there is none, ``lb == ub`` fixes an entry.
    """

    P: np.ndarray
    q: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    @classmethod
    def of(cls, P, q, lb, ub):
        """The problem as float arrays, shapes checked.

        Raises
        ------
        ValueError
            If the shapes are not (k, k), (k,), (k,), (k,).
        """
        P, q = np.asarray(P, dtype=float), np.asarray(q, dtype=float)
        lb, ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
        k = q.size
        if q.shape != (k,) or P.shape != (k, k) or lb.shape != (k,) or ub.shape != (k,):
            raise ValueError(
                f"box QP: expected P (k, k), q, lb, ub (k,), got {P.shape}, {q.shape}, {lb.shape}, {ub.shape}"
            )
        return cls(P, q, lb, ub)

    @property
    def k(self):
        """Number of variables."""
        return self.q.size


@dataclass(frozen=True)
class QPSolution:
    """Solution of a box QP as a backend returned it.

    Attributes
    ----------
    x : ndarray, shape (k,)
    found : bool
        The backend's status means an optimal solution (its ``STATUS`` table).
    status : str
        The message of the backend's status code.
    problem : QPProblem or None
        The problem solved; :meth:`is_optimal` checks ``x`` against it.
    """

    x: np.ndarray
    found: bool
    status: str
    problem: QPProblem | None = None

    def primal_residual(self, lb, ub):
        """Largest bound violation of ``x``.

        Parameters
        ----------
        lb, ub : ndarray, shape (k,)

        Returns
        -------
        float
            ``max(lb - x, x - ub, 0)``, in units of ``x`` (``inf`` if ``x`` is not finite).
        """
        if not np.isfinite(self.x).all():
            return np.inf
        return _primal(self.x, lb, ub)

    def dual_residual(self, P, q, lb, ub):
        """Residual of the optimality conditions: the projected gradient step.

        ``x`` is optimal for the convex box QP if and only if
        ``x = clip(x - t (P x + q), lb, ub)`` for some (every) ``t > 0``.  With
        ``t = 1 / max_i P_ii`` (the largest entry of a semidefinite ``P``)
        the residual is invariant to scaling the objective and has the units
        of ``x``: it is about how far ``x`` is from the optimum along the
        well-conditioned directions.

        Parameters
        ----------
        P : ndarray, shape (k, k)
        q, lb, ub : ndarray, shape (k,)

        Returns
        -------
        float
            ``||x - clip(x - t (P x + q), lb, ub)||_inf`` (``inf`` if ``x`` is not finite).
        """
        if not np.isfinite(self.x).all():
            return np.inf
        return _dual(self.x, P, q, lb, ub)

    def failure(self, eps=CHECK_EPS, problem=None):
        """Why this is not an optimal solution of ``problem``, or None if it is.

        Parameters
        ----------
        eps : float
            Accepted primal and dual residual relative to ``max(1, ||x||_inf)``.
        problem : QPProblem or None
            Defaults to :attr:`problem`.

        Returns
        -------
        str or None
            ``"status <message>"``, followed by what failed.
        """
        problem = problem if problem is not None else self.problem
        if problem is None:
            raise ValueError("QPSolution.failure: the solution carries no problem; pass one")
        if not self.found:
            return f"status {self.status}"
        x = self.x
        if x.shape != (problem.k,) or not np.isfinite(x).all():
            return f"status {self.status}, but x is not a finite array of shape ({problem.k},)"
        if not x.size:
            return None
        tol = eps * max(1.0, float(np.abs(x).max()))
        primal = _primal(x, problem.lb, problem.ub)
        if primal > tol:
            return f"status {self.status}, but x violates a bound by {primal:.3g} > {tol:.3g}"
        dual = _dual(x, problem.P, problem.q, problem.lb, problem.ub)
        if dual > tol:
            return f"status {self.status}, but the optimality residual is {dual:.3g} > {tol:.3g}"
        return None

    def is_optimal(self, eps=CHECK_EPS, problem=None):
        """Status optimal, ``x`` finite, bounds and optimality conditions met within ``eps``.

        Parameters
        ----------
        eps : float
            Accepted residuals relative to ``max(1, ||x||_inf)``.
        problem : QPProblem or None
            Defaults to :attr:`problem`.

        Returns
        -------
        bool
        """
        return self.failure(eps, problem) is None


class QPBackend:
    """Base class of the backends: map the status, check, return or raise.

    A subclass sets ``name`` and ``STATUS`` and implements :meth:`solve`.
    Instances may keep their solver between calls (set up once, then update).

    Attributes
    ----------
    name : str
        The backend's name (the ``qp`` strategy's ``backend`` parameter).
    STATUS : dict
        ``{library status code: (ok, message)}``; a code not listed is a failure.
    eps : float
        Accepted residuals of :meth:`QPSolution.failure`.
    """

    name: ClassVar[str] = "base"
    STATUS: ClassVar[dict] = {}
    eps = CHECK_EPS

    def __call__(self, P, q, lb, ub):
        """Solve the box QP and check the solution.

        Parameters
        ----------
        P : ndarray, shape (k, k)
            Symmetric positive semidefinite.
        q, lb, ub : ndarray, shape (k,)

        Returns
        -------
        QPSolution
            Optimal within :attr:`eps`; it carries the problem.

        Raises
        ------
        QPError
            The status is not optimal or the solution fails the checks; the
            exception carries the problem and the solution.
        """
        problem = QPProblem.of(P, q, lb, ub)
        x, code = self.solve(problem)
        ok, message = self.STATUS.get(code, (False, f"unknown status {code!r}"))
        x = np.full(problem.k, np.nan) if x is None else np.asarray(x, dtype=float).reshape(-1)
        sol = QPSolution(x, ok, message, problem)
        reason = sol.failure(self.eps)
        if reason is not None:
            raise QPError(
                f"QP backend {self.name}: {reason}", reason=reason, backend=self.name, problem=problem, solution=sol
            )
        return sol

    def solve(self, problem):  # pragma: no cover - abstract
        """The library call.

        Parameters
        ----------
        problem : QPProblem

        Returns
        -------
        x : array_like, shape (k,), or None
            None if the library returned no point.
        code : hashable
            The library's status code, a key of ``STATUS``.
        """
        raise NotImplementedError


def _primal(x, lb, ub):
    """:meth:`QPSolution.primal_residual` of a finite ``x`` (few numpy calls: it runs every solve)."""
    return max(float(np.maximum(lb - x, x - ub).max()), 0.0) if x.size else 0.0


def _dual(x, P, q, lb, ub):
    """:meth:`QPSolution.dual_residual` of a finite ``x``."""
    if not x.size:
        return 0.0
    norm = float(P.diagonal().max())  # the largest entry of a semidefinite P
    t = 1.0 / norm if norm > 0 else 1.0
    step = np.minimum(np.maximum(x - t * (P @ x + q), lb), ub)
    return float(np.abs(x - step).max())


def upper_csc_pattern(k):
    """Row and column indices of a dense upper triangle (k, k) in CSC order.

    Returns
    -------
    rows, cols : ndarray of int, shape (k (k + 1) / 2,)
        Sorted by column, then row.
    """
    iu = np.triu_indices(k)
    order = np.lexsort((iu[0], iu[1]))  # by column, then row
    return iu[0][order], iu[1][order]
