"""Box-constrained QP backends with one signature.

Each backend solves

    minimise 1/2 x^T P x + q^T x   subject to   lb <= x <= ub

for a symmetric positive definite ``P`` (k, k) and returns a :class:`QPSolution`.
Backends import their library lazily; :data:`BACKENDS` maps a name to a class
whose instances keep their solver between calls (set up once, then updated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SpecError

#: Requested accuracy of every backend (absolute and relative).
EPS = 1e-10


@dataclass(frozen=True)
class QPSolution:
    """Solution of a box QP.

    Attributes
    ----------
    x : ndarray, shape (k,)
    found : bool
        The backend reports an optimal solution.
    status : str
        The backend's own status text.
    """

    x: np.ndarray
    found: bool
    status: str

    def primal_residual(self, lb, ub):
        """Largest bound violation of ``x``."""
        return float(max(np.max(lb - self.x, initial=0.0), np.max(self.x - ub, initial=0.0)))


class OSQPBackend:
    """OSQP through its direct API: set up once per size, then ``update`` and solve.

    Tolerances ``EPS``, solution polishing on, so active bounds are met exactly.
    """

    name = "osqp"

    def __init__(self):
        self._prob, self._k = None, None

    def __call__(self, P, q, lb, ub):
        import osqp
        import scipy.sparse as sp

        k = q.size
        if self._k != k:
            self._rows, self._cols = rows, cols = _upper_csc_pattern(k)
            pattern = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(k, k))
            self._prob = osqp.OSQP()
            self._prob.setup(
                pattern, q, sp.eye(k, format="csc"), lb, ub, eps_abs=EPS, eps_rel=EPS,
                polishing=True, verbose=False, max_iter=100_000,
            )
            self._k = k
        self._prob.update(Px=P[self._rows, self._cols], q=q, l=lb, u=ub)
        res = self._prob.solve(raise_error=False)
        status = str(res.info.status)
        return QPSolution(np.array(res.x, dtype=float), status.startswith("solved") and "inaccurate" not in status, status)


class ClarabelBackend:
    """Clarabel through its direct API: ``[I; -I] x + s = [ub; -lb]``, ``s >= 0``.

    Rows of infinite bounds are left out.  The solver is set up once per size
    and pattern of finite bounds, then its data are updated.
    """

    name = "clarabel"

    def __init__(self):
        import clarabel

        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = s.tol_ktratio = EPS
        self._settings = s
        self._key, self._solver = None, None

    def __call__(self, P, q, lb, ub):
        import clarabel
        import scipy.sparse as sp

        k = q.size
        up, lo = np.isfinite(ub), np.isfinite(lb)
        rows, cols = _upper_csc_pattern(k)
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
        status = str(sol.status)
        return QPSolution(np.array(sol.x, dtype=float), status == "Solved", status)


class CvxpyBackend:
    """cvxpy: a parameterised problem built once per size and re-solved.

    ``P = L^T L`` (Cholesky) makes the objective ``1/2 ||L x + L^{-T} q||^2``
    disciplined-parametrized (DPP), so cvxpy compiles it once.
    """

    name = "cvxpy"

    def __init__(self):
        self.solver = "CLARABEL"
        self._k = None

    def __call__(self, P, q, lb, ub):
        import cvxpy as cp

        k = q.size
        if self._k != k:
            self._x = cp.Variable(k)
            self._L = cp.Parameter((k, k))
            self._d = cp.Parameter(k)
            self._lb, self._ub = cp.Parameter(k), cp.Parameter(k)
            objective = cp.Minimize(0.5 * cp.sum_squares(self._L @ self._x - self._d))
            cons = [self._x >= self._lb, self._x <= self._ub]
            self._prob = cp.Problem(objective, cons)
            self._k = k
        L = np.linalg.cholesky(P).T  # P = L^T L
        self._L.value = L
        self._d.value = -np.linalg.solve(L.T, q)
        big = 1e6  # cvxpy parameters must be finite
        self._lb.value, self._ub.value = np.maximum(lb, -big), np.minimum(ub, big)
        try:
            self._prob.solve(
                solver=self.solver, warm_start=True, tol_gap_abs=EPS, tol_gap_rel=EPS, tol_feas=EPS
            )
        except cp.error.SolverError as exc:
            return QPSolution(np.full(k, np.nan), False, f"solver error: {exc}")
        x = self._x.value
        found = self._prob.status == cp.OPTIMAL and x is not None
        return QPSolution(np.asarray(x if x is not None else np.full(k, np.nan), dtype=float), found, self._prob.status)


def _upper_csc_pattern(k):
    """Row and column indices of a dense upper triangle (k, k) in CSC order."""
    iu = np.triu_indices(k)
    order = np.lexsort((iu[0], iu[1]))  # by column, then row
    return iu[0][order], iu[1][order]


BACKENDS = {cls.name: cls for cls in (OSQPBackend, ClarabelBackend, CvxpyBackend)}


def make_backend(name):
    """A backend instance by name; the error lists the available ones."""
    if name not in BACKENDS:
        raise SpecError(f"strategy_params.backend: expected one of {sorted(BACKENDS)}, got {name!r}")
    return BACKENDS[name]()
