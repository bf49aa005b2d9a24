"""``lex``: per-step lexicographic box QP over priority levels of the servo rows."""

from __future__ import annotations

import math

import numpy as np

from dynamics.errors import ParameterError, StrategyError
from dynamics.tolerances import ACTIVE_TOL

from .base import Reduction, ReductionStrategy, ServoTask
from .lsq import box_lsq
from .qp import make_backend

#: Weight ratio between consecutive levels when a level cannot be fixed by equality.
WEIGHT_RATIO = 1e3
#: Augmented-Lagrangian penalty relative to the level's own Hessian (trace ratio).
PENALTY_RATIO = 1e3
#: Iteration limit of the augmented-Lagrangian loop of one level.
MAX_AL_ITER = 50
#: Relative tolerance on the equality residual ``||A u - d||_inf / (1 + ||d||_inf)``.
EQ_TOL = 1e-11
#: Relative singular-value threshold of the rank tests.
RANK_TOL = 1e-10


def level_groups(levels, l):
    """Row groups ``[[rows of level 1], [rows of level 2], ...]`` from a level number per row.

    ``levels`` (l,) of positive ints, 1 = most important; rows with equal
    numbers share a level; groups are ordered by level number.
    """
    levels = [int(v) for v in levels]
    if len(levels) != l or min(levels) < 1:
        raise ParameterError("levels", f"expected {l} positive level numbers (one per servo row), got {levels}")
    return [[j for j in range(l) if levels[j] == v] for v in sorted(set(levels))]


def reduction_rows(B, weights, groups, free):
    """``S`` (l_c, l) whose equations ``S r_s = 0`` are the lexicographic optimality conditions.

    With the held inputs fixed, the free inputs F (l_c) and the linearized
    residual ``r = B du``, level k (rows L_k, earlier levels fixed) is
    optimal in the directions ``N_{k-1}`` (null space of the earlier levels'
    ``B_{L_j F}``, ``N_0 = I``) when ``N_{k-1}^T B_{L_k F}^T W_k r_{L_k} = 0``.
    With ``P_k = B_{L_k F} N_{k-1} = U Sigma V^T`` of rank ``rho_k``:

    * ``rho_k = |L_k|`` (full row rank): the conditions say ``r_{L_k} = 0``;
      the block is the identity rows ``E_{L_k}`` -- the level is kept, as the
      seed keeps rows;
    * otherwise ``U_rho^T W_k E_{L_k}`` (rho_k rows): the level's weighted
      least-squares stationarity.

    Then ``N_k = N_{k-1} V_{:, rho_k:}``.  The blocks have ``sum rho_k = l_c``
    rows when ``B_F`` has full column rank; any missing rows are the
    weighted least-squares rows ``N^T B_F^T W`` of the remaining directions.
    """
    l = B.shape[0]
    F = np.nonzero(free)[0]
    N = np.eye(F.size)
    blocks = []
    for rows in groups:
        if N.shape[1] == 0:
            break
        P = B[np.ix_(rows, F)] @ N
        U, sv, Vt = np.linalg.svd(P)
        rank = int(np.sum(sv > RANK_TOL * max(sv.max(initial=0.0), np.abs(B).max(), 1e-300)))
        if rank == 0:
            continue
        E = np.eye(l)[rows]
        blocks.append(E if rank == len(rows) else U[:, :rank].T @ (weights[rows, None] * E))
        N = N @ Vt[rank:].T
    if N.shape[1]:
        blocks.append(N.T @ B[:, F].T * weights[None, :])
    return np.vstack(blocks) if blocks else np.zeros((0, l))


class Lexicographic(ReductionStrategy):
    """Strict priorities between servo rows: one box QP per level, earlier levels fixed.

    With the linearized servo residual ``r(u) = B (u - u*)`` (m/s^2),
    ``W`` the row weights and the rows grouped into levels ``L_1, L_2, ...``::

        level 1:  u_1 = argmin ||W^(1/2) B_{L_1} (u - u*)||^2 over the box;
        level k:  u_k = argmin ||W^(1/2) B_{L_k} (u - u*)||^2 over the box with
                  B_{L_j} u = B_{L_j} u_{k-1} for every j < k.

    Every minimiser of a least-squares level shares its ``B_{L_j} u``, so the
    equality is exactly "level j stays optimal".  When the earlier rows
    restricted to the free inputs lack full row rank, the equality is
    replaced by weighting the earlier levels ``1e3`` times more in level k.

    ``backend = "active-set"`` (default) solves each level exactly by the
    primal active-set method of :func:`reduction.lsq.box_lsq` (minimum-norm
    steps in the null space of the equalities: a level with fewer rows than
    free inputs is no difficulty).  A QP backend name instead solves box QPs
    ``1/2 u^T P u + q^T u``, the equality by the method of multipliers
    (``min f_k + lam^T (A u - d) + rho/2 ||A u - d||^2``, then
    ``lam += rho (A u - d)``), with a small ``regularization``
    ``||u - u_prev||^2`` (relative to ``trace(B^T W B)``) so that a level
    with fewer rows than inputs is strictly convex.  Only OSQP is offered:
    Clarabel at the backends' 1e-10 tolerances stops at "AlmostSolved" on
    those nearly flat QPs, and cvxpy's re-solves make a saturated run ~10x
    slower (one box QP per multiplier iteration).

    Output: the inputs at a bound of the final ``u`` (within ``ACTIVE_TOL``)
    are held there; the free inputs get the ``S`` of
    :func:`reduction_rows`, the lexicographic optimality conditions.  The
    re-solved nonlinear step then reproduces the QP optimum to first order
    and keeps every full-rank level exactly (``r_{L_k} = 0`` holds on the
    nonlinear step, as ``seed`` keeps its rows), rather than freezing the
    linear prediction's torques (holding all inputs would carry its
    linearization error into the priority rows).  With two rows and one
    saturated input this is ``seed``'s answer: the torque held at its bound
    and the priority row kept.

    Parameters
    ----------
    levels : list of int
        Level of each servo row (l,), 1 = most important; empty: from
        ``priority``.
    priority : list of int
        Rows, most important first: its first row alone at level 1, the rest
        at level 2; empty: the task's priority.
    backend : {"active-set", "osqp"}
    regularization : float
        QP backends only: tie-breaking weight relative to ``trace(B^T W B)``
        (dimensionless).
    """

    name = "lex"
    parameters = {"levels": [], "priority": [], "backend": "active-set", "regularization": 1e-7}
    choices = {"backend": ("active-set", "osqp")}
    ranges = {"regularization": (0.0, math.inf)}

    def __init__(self, **params):
        super().__init__(**params)
        order = [int(p) for p in self.params["priority"]]
        if sorted(order) != list(range(len(order))):
            raise ParameterError("priority", f"expected a permutation of 0..{len(order) - 1}, got {order}")
        if any(int(v) < 1 for v in self.params["levels"]):
            raise ParameterError("levels", f"expected positive level numbers, got {self.params['levels']}")
        name = self.params["backend"]
        self._backend = None if name == "active-set" else make_backend(name)

    def check_rows(self, l):
        """Check ``levels`` and ``priority`` against ``l`` servo rows (before a run; :func:`studies.runner.build`).

        Raises
        ------
        ParameterError
            On ``levels`` if not one level per row, on ``priority`` if not
            every row once.
        """
        if self.params["levels"]:
            level_groups(self.params["levels"], l)
        elif self.params["priority"] and len(self.params["priority"]) != l:
            raise ParameterError("priority", f"expected the {l} servo rows 0..{l - 1}, got {self.params['priority']}")

    def groups(self, task):
        """The row groups of the levels for ``task``."""
        if self.params["levels"]:
            return level_groups(self.params["levels"], task.l)
        order = [int(p) for p in self.params["priority"]] or list(task.priority)
        if len(order) != task.l:
            raise ParameterError("priority", f"expected {task.l} rows, got {order}")
        return [order[:1], order[1:]] if task.l > 1 else [order]

    def reduce(self, task: ServoTask) -> Reduction:
        groups = self.groups(task)
        fixed, fixed_values = task.clamped() if task.round else (task.held, task.held_values)
        u, info = self.solve(task, groups, fixed, fixed_values)
        at_upper = u >= task.upper - ACTIVE_TOL
        at_lower = u <= task.lower + ACTIVE_TOL
        held = fixed | at_upper | at_lower
        values = np.where(fixed, fixed_values, np.where(at_upper, task.upper, task.lower))
        S = reduction_rows(task.B, task.weights, groups, ~held)
        return Reduction(held, values, S, info)

    def solve(self, task, groups, fixed, fixed_values):
        """The lexicographic optimum ``u`` (l,) with ``fixed`` inputs at ``fixed_values``; and diagnostics."""
        B, w = task.B, task.weights
        lb = np.where(fixed, fixed_values, task.lower)
        ub = np.where(fixed, fixed_values, task.upper)
        u = np.clip(task.u_star, lb, ub)  # feasible start of level 1
        info = {"qp_solves": 0, "lex_weighted_levels": 0, "lex_iterations": 0}
        if fixed.all():
            return u, info
        done = []  # rows of the levels fixed so far
        for rows in groups:
            A, c, wk = B[rows], B[rows] @ task.u_star, w[rows]
            E = d = None
            if done:
                E, d = B[done], B[done] @ u
                sv = np.linalg.svd(E[:, ~fixed], compute_uv=False)
                if not (sv.size == len(done) and sv.min() > RANK_TOL * max(sv.max(), 1e-300)):
                    info["lex_weighted_levels"] += 1  # earlier levels by weight, not by equality
                    A, c, wk = np.vstack([A, E]), np.concatenate([c, d]), np.concatenate([wk, WEIGHT_RATIO * w[done]])
                    E = d = None
            u = self._level(task, A, c, wk, lb, ub, u, E, d, info)
            done += list(rows)
        return np.clip(u, task.lower, task.upper), info

    def _level(self, task, A, c, w, lb, ub, u0, E, d, info):
        """One level: ``argmin ||W^(1/2) (A u - c)||^2`` over the box, ``E u = d`` if given."""
        if self._backend is None:
            u, it, ok = box_lsq(A, c, w, lb, ub, u0, E, d)
            info["lex_iterations"] += it
            if not ok:
                raise StrategyError(f"active-set least squares did not converge in {it} iterations")
            return u
        l = task.l
        H = A.T @ (w[:, None] * A)
        reg = float(self.params["regularization"]) * max(np.trace(task.B.T @ (task.weights[:, None] * task.B)), 1e-300)
        P = 2 * (H + reg * np.eye(l))
        q = -2 * (A.T @ (w * c) + reg * task.u_prev)
        if E is None:
            return self._qp(P, q, lb, ub, info)
        return self._equality(P, q, E, d, lb, ub, info)

    def _equality(self, P, q, A, d, lb, ub, info):
        """``argmin 1/2 u^T P u + q^T u`` over the box with ``A u = d``: method of multipliers."""
        rho = PENALTY_RATIO * max(np.trace(P), 1e-300) / max(np.trace(A.T @ A), 1e-300)
        lam = np.zeros(A.shape[0])
        PA = P + rho * (A.T @ A)
        scale = 1.0 + np.abs(d).max()
        for it in range(1, MAX_AL_ITER + 1):  # noqa: B007 - the count is read after the loop
            u = self._qp(PA, q + A.T @ (lam - rho * d), lb, ub, info)
            gap = A @ u - d
            if np.abs(gap).max() <= EQ_TOL * scale:
                break
            lam = lam + rho * gap
        info["lex_iterations"] += it
        return u

    def _qp(self, P, q, lb, ub, info):
        """``argmin 1/2 x^T P x + q^T x`` over ``[lb, ub]``, inputs with ``lb = ub`` eliminated.

        The unconstrained minimiser is returned when it lies in the box; the
        backend solves the rest (counted in ``info["qp_solves"]``).
        """
        x = lb.copy()
        F = np.nonzero(lb < ub)[0]
        if F.size == 0:
            return x
        H = np.nonzero(lb >= ub)[0]
        PF, qF = P[np.ix_(F, F)], q[F] + P[np.ix_(F, H)] @ x[H]
        xF = np.linalg.solve(PF, -qF)
        if np.any(xF < lb[F]) or np.any(xF > ub[F]):
            sol = self._backend(PF, qF, lb[F], ub[F])
            info["qp_solves"] += 1
            if not sol.found or not np.all(np.isfinite(sol.x)):
                raise StrategyError(f"QP backend {self._backend.name} failed: status {sol.status}")
            xF = sol.x
        x[F] = np.clip(xF, lb[F], ub[F])
        return x
