"""The QPs of ``mpc``'s plan: the warm-started active set, a cold one, a backend; the rate rows.

:class:`PlanSolver` solves one step's QPs (:class:`reduction.mpc.MPC`) and
counts what it did (``info``).  The box QP is solved by the primal active
set of :mod:`reduction.mpc_model` from the shifted plan, a cold active set,
else the backend; with general rows (the torque-rate constraints between
blocks, :mod:`reduction.mpc_rate`) the box optimum where it meets them, else
a backend that takes rows (:func:`reduction.qp.general.solve_general_qp`).
"""

from __future__ import annotations

import time

import numpy as np

from .errors import QPError, StrategyError
from .mpc_model import box_qp_active_set
from .qp import make_backend
from .qp.general import solve_general_qp

#: Rate rows' excess (N m) up to which the box QP's optimum counts as meeting them.
RATE_TOL = 1e-12


class PlanSolver:
    """One run's QP solves for ``mpc``.

    Parameters
    ----------
    backend : str
        Box-QP backend (:func:`reduction.qp.make_backend`) where the active set does not settle.
    rate_backend : {"clarabel", "osqp", "daqp"}
        Backend of the QPs with rate rows.
    warm_start : bool
        Try the active set from the warm start first.

    Attributes
    ----------
    solves, backend_calls, cold_starts, inexact, rate_solves : int
        Counts since :meth:`start_step`.
    qp_time : float
        Seconds in the solves since :meth:`start_step`.
    """

    def __init__(self, backend, rate_backend, warm_start=True):
        self.backend_name, self.rate_backend, self.warm_start = backend, rate_backend, bool(warm_start)
        self._backend = make_backend(backend)
        self.reset()
        self.start_step()

    def reset(self):
        """A new run: the rows are not known to bind."""
        self._rows_bound = False

    def start_step(self):
        """Zero the counts."""
        self.solves = self.backend_calls = self.cold_starts = self.inexact = self.rate_solves = 0
        self.qp_time = 0.0

    def info(self):
        """The counts as ``Reduction.info`` entries."""
        return {
            "qp_solves": self.solves,
            "backend_calls": self.backend_calls,
            "cold_starts": self.cold_starts,
            "qp_inexact": self.inexact,
            "rate_solves": self.rate_solves,
            "qp_time_us": 1e6 * self.qp_time,
        }

    def solve(self, P, q, lb, ub, warm=None, rows=None):
        """Solve the QP: the warm-started active set, a cold one, else the backend.

        ``rows``: :class:`~reduction.mpc_rate.Rows` that constrain ``x``
        too (None: the box QP).  The box
        QP's optimum is then the answer where it meets the rows (the rows
        only shrink the feasible set); otherwise the backend solves the QP
        with the rows (:func:`~reduction.qp.general.solve_general_qp`).

        The active set stops only at the exact optimum; a longer cold start
        (from the box's projection of 0, ``4 k`` iterations) catches the steps
        where the shifted plan is a poor guess (noisy measurements).  A
        backend answer that fails its optimality check but is finite is
        clipped to the box and used (``info["qp_inexact"]`` counts them): a
        plan near the optimum is still a feasible torque, whereas ending the
        run would not be.
        """
        if rows is not None and rows.C.shape[0]:
            return self.solve_rows(P, q, lb, ub, warm, rows)
        t0 = time.perf_counter()
        self.solves += 1
        try:
            if warm is not None and self.warm_start:
                x = box_qp_active_set(P, q, lb, ub, np.clip(warm, lb, ub))
                if x is not None:
                    return x
                x = box_qp_active_set(P, q, lb, ub, np.clip(np.zeros_like(q), lb, ub), max_iter=4 * q.size)
                if x is not None:
                    self.cold_starts += 1
                    return x
            self.backend_calls += 1
            return self.backend_solution(P, q, lb, ub)
        finally:
            self.qp_time += time.perf_counter() - t0

    def solve_rows(self, P, q, lb, ub, warm, rows):
        """:meth:`solve` with the rows ``lo <= C x <= hi``: the box optimum if it meets them, else the backend.

        Where the rows bound at the previous QP the box QP is not tried (its
        active set would run to its iteration limit first); a QP where the
        box optimum met them again tries it first at the next one.
        """
        if not self._rows_bound:  # the box QP first, unless the rows bound at the previous solve
            x = self.solve(P, q, lb, ub, warm)
            if rows.violation(x) <= RATE_TOL:
                return x
        else:
            self.solves += 1
        self._rows_bound = True
        t0 = time.perf_counter()
        self.backend_calls += 1
        self.rate_solves += 1
        name = self.rate_backend
        try:
            x = solve_general_qp(name, P, q, lb, ub, rows.C, rows.lo, rows.hi)
        except QPError as exc:
            x = getattr(exc.solution, "x", None)
            if x is None or not np.all(np.isfinite(x)):
                raise StrategyError(f"QP backend {name} failed with the rate rows: {exc}") from exc
            self.inexact += 1
        except Exception as exc:  # a backend may raise on failure
            raise StrategyError(f"QP backend {name} failed with the rate rows: {exc}") from exc
        finally:
            self.qp_time += time.perf_counter() - t0
        self._rows_bound = rows.violation(x) > -RATE_TOL  # an active row
        return np.clip(x, lb, ub)

    def backend_solution(self, P, q, lb, ub):
        """The backend's solution clipped to the box; an unchecked but finite one counted as inexact."""
        name = self.backend_name
        try:
            x = self._backend(P, q, lb, ub).x
        except QPError as exc:
            x = getattr(exc.solution, "x", None)
            if x is None or not np.all(np.isfinite(x)):
                raise StrategyError(f"QP backend {name} failed: {exc}") from exc
            self.inexact += 1
        except Exception as exc:  # a backend may raise on failure
            raise StrategyError(f"QP backend {name} failed: {exc}") from exc
        return np.clip(x, lb, ub)
