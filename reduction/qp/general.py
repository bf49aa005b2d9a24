"""QPs with general linear inequalities besides the box, for ``mpc``'s torque-rate constraints.

    minimise 1/2 x^T P x + q^T x   subject to   lb <= x <= ub,   lo <= C x <= hi

The box backends (:mod:`.base`) take only the box; Clarabel, OSQP and DAQP
take general rows too, and :func:`solve_general_qp` calls them directly, with
the settings of the box backends (tolerance :data:`~.base.EPS`).  The answer
is checked for status and feasibility (box and rows within
:data:`~.base.CHECK_EPS` of ``max(1, ||x||_inf)``); optimality is the
backend's word, since the projected-gradient check of the box QP does not
apply to general rows.
"""

from __future__ import annotations

import numpy as np

from dynamics.errors import QPError

from .base import CHECK_EPS, EPS, QPProblem, QPSolution, upper_csc_pattern

#: Backends :func:`solve_general_qp` can call.
GENERAL_BACKENDS = ("clarabel", "osqp", "daqp")


def solve_general_qp(name, P, q, lb, ub, C, lo, hi):
    """Solve the QP with box and general rows by backend ``name``.

    Parameters
    ----------
    name : {"clarabel", "osqp", "daqp"}
    P : ndarray, shape (k, k)
        Symmetric positive definite.
    q, lb, ub : ndarray, shape (k,)
        Finite bounds.
    C : ndarray, shape (m, k)
    lo, hi : ndarray, shape (m,)
        Finite row bounds.

    Returns
    -------
    ndarray, shape (k,)
        The solution, feasible within ``CHECK_EPS`` (relative).

    Raises
    ------
    QPError
        Status not optimal, or the answer infeasible; ``solution`` carries the
        backend's ``x`` (or NaN).
    """
    if name not in GENERAL_BACKENDS:
        raise ValueError(f"general QP: expected a backend in {GENERAL_BACKENDS}, got {name!r}")
    x, ok, status = _SOLVERS[name](P, q, lb, ub, C, lo, hi)
    x = np.full(q.size, np.nan) if x is None else np.asarray(x, dtype=float).reshape(-1)
    reason = None if ok else f"status {status}"
    if reason is None:
        violation = row_violation(x, lb, ub, C, lo, hi)
        tol = CHECK_EPS * max(1.0, float(np.abs(x).max()) if x.size else 0.0)
        if not violation <= tol:
            reason = f"status {status}, but x violates a constraint by {violation:.3g} > {tol:.3g}"
    if reason is not None:
        problem = QPProblem.of(P, q, lb, ub)
        sol = QPSolution(x, ok, status, problem)
        raise QPError(f"QP backend {name}: {reason}", reason=reason, backend=name, problem=problem, solution=sol)
    return x


def row_violation(x, lb, ub, C, lo, hi):
    """Largest violation (units of ``x`` and ``C x``) of the box and the rows; ``inf`` if ``x`` is not finite."""
    if not np.all(np.isfinite(x)):
        return np.inf
    Cx = C @ x
    parts = [np.maximum(lb - x, x - ub), np.maximum(lo - Cx, Cx - hi), np.zeros(1)]
    return float(np.concatenate(parts).max())


def _clarabel(P, q, lb, ub, C, lo, hi):
    """Clarabel in units ``x = sigma y`` (sigma: largest bound), objective over its largest curvature."""
    import clarabel

    k = q.size
    sigma = max(float(np.abs(np.concatenate([lb, ub])).max()), 1e-300)
    Ps, qs = sigma * sigma * P, sigma * q
    c = 1.0 / float(Ps.diagonal().max())
    rows, cols = upper_csc_pattern(k)
    import scipy.sparse as sp  # here: validate imports no scipy

    Pu = sp.csc_matrix(((c * Ps)[rows, cols], (rows, cols)), shape=(k, k))
    I = np.eye(k)
    A = sp.csc_matrix(np.vstack([I, -I, C, -C]))
    b = np.concatenate([ub, -lb, hi, -lo]) / sigma
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = s.tol_ktratio = EPS
    sol = clarabel.DefaultSolver(Pu, c * qs, A, b, [clarabel.NonnegativeConeT(b.size)], s).solve()
    return sigma * np.array(sol.x, dtype=float), sol.status == clarabel.SolverStatus.Solved, str(sol.status)


def _osqp(P, q, lb, ub, C, lo, hi):
    """OSQP with the rows ``[I; C]``, polishing on."""
    import osqp

    k = q.size
    rows, cols = upper_csc_pattern(k)
    prob = osqp.OSQP()
    import scipy.sparse as sp  # here: validate imports no scipy

    prob.setup(
        sp.csc_matrix((P[rows, cols], (rows, cols)), shape=(k, k)),
        q,
        sp.csc_matrix(np.vstack([np.eye(k), C])),
        np.concatenate([lb, lo]),
        np.concatenate([ub, hi]),
        eps_abs=EPS,
        eps_rel=EPS,
        polishing=True,
        verbose=False,
        max_iter=100_000,
    )
    res = prob.solve(raise_error=False)
    return np.array(res.x, dtype=float), res.info.status_val == osqp.SolverStatus.OSQP_SOLVED, str(res.info.status)


def _daqp(P, q, lb, ub, C, lo, hi):
    """DAQP: the box as its simple bounds, then the rows of ``C``."""
    import daqp

    bu = np.ascontiguousarray(np.concatenate([ub, hi]))
    bl = np.ascontiguousarray(np.concatenate([lb, lo]))
    x, _, flag, _ = daqp.solve(
        np.ascontiguousarray(P), np.ascontiguousarray(q), np.ascontiguousarray(C), bu, bl, primal_tol=EPS
    )
    return np.array(x, dtype=float), int(flag) == 1, f"exit flag {int(flag)}"


_SOLVERS = {"clarabel": _clarabel, "osqp": _osqp, "daqp": _daqp}
