"""Least squares over a box with linear equalities: a primal active-set method.

Used by the lexicographic strategy (:mod:`reduction.lex`): each priority
level is such a problem, the earlier levels entering as equalities.  Exact up
to round-off (no solver tolerance), and indifferent to rank deficiency: the
steps are minimum-norm least-squares steps in the null space of the
equalities, so flat directions (fewer rows than free inputs) stay where the
start put them.
"""

from __future__ import annotations

import numpy as np

from dynamics.tolerances import KKT_TOL

#: Relative singular-value threshold of the null-space and rank computations.
RANK_TOL = 1e-10


def null_space(E):
    """Orthonormal basis (f, f - rank) of the null space of ``E`` (k, f), by SVD."""
    if E.shape[0] == 0:
        return np.eye(E.shape[1])
    _, sv, Vt = np.linalg.svd(E)
    rank = int(np.sum(sv > RANK_TOL * max(sv.max(initial=0.0), 1e-300)))
    return Vt[rank:].T


def box_lsq(A, c, w, lb, ub, u0, E=None, d=None, max_iter=None):
    """``argmin ||W^(1/2) (A u - c)||^2`` s.t. ``E u = d`` and ``lb <= u <= ub``.

    Primal active set (Haerkegaard's allocation method with equalities): from
    a feasible ``u0``, the working set W holds the inputs at a bound; each
    iteration takes the least-squares step ``p`` of the free inputs in the
    null space ``Z`` of ``E_F`` (``p_F = Z z``, ``z`` the minimum-norm
    solution of ``M_F Z z = -(M u - r)``, ``M = W^(1/2) A``, ``r = W^(1/2) c``).
    If ``u + p`` leaves the box it steps to the first bound and adds it to
    W; otherwise, with the gradient ``g = M^T (M u - r)`` and the equality
    multipliers ``mu`` (least squares of ``E_F^T mu = -g_F``), the bound
    multipliers are ``lam_j = -s_j (g + E^T mu)_j`` (``s_j = +1`` at an upper,
    -1 at a lower bound): the most negative is released, or the KKT point is
    reached when all are >= 0.  Inputs with ``lb = ub`` are never released.

    Parameters
    ----------
    A : ndarray, shape (k, l)
    c : ndarray, shape (k,)
    w : ndarray, shape (k,)
        Row weights (>= 0).
    lb, ub : ndarray, shape (l,)
    u0 : ndarray, shape (l,)
        Feasible start: within the box and ``E u0 = d``.
    E : ndarray, shape (m, l) or None
    d : ndarray, shape (m,) or None
    max_iter : int or None
        Iteration limit (default ``10 l + 20``).

    Returns
    -------
    u : ndarray, shape (l,)
    iterations : int
    converged : bool
        False if the iteration limit stopped it (``u`` is then feasible but
        not necessarily optimal).
    """
    l = lb.size
    E = np.zeros((0, l)) if E is None else np.asarray(E, float)
    sw = np.sqrt(np.asarray(w, float))
    M, r = sw[:, None] * A, sw * c
    u = np.clip(np.asarray(u0, float), lb, ub)
    pinned = lb >= ub
    at = pinned | (u <= lb) | (u >= ub)
    scale = np.linalg.norm(M) ** 2 + 1e-300
    max_iter = 10 * l + 20 if max_iter is None else max_iter
    for it in range(1, max_iter + 1):
        F = np.nonzero(~at)[0]
        res = M @ u - r
        p = np.zeros(l)
        if F.size:
            Z = null_space(E[:, F])
            if Z.shape[1]:
                p[F] = Z @ np.linalg.lstsq(M[:, F] @ Z, -res, rcond=None)[0]
        target = u + p
        outside = (target > ub) | (target < lb)
        if outside.any():
            alpha, block = 1.0, -1
            for j in F[outside[F]]:
                a = ((ub[j] if p[j] > 0 else lb[j]) - u[j]) / p[j]
                if a < alpha:
                    alpha, block = a, j
            u = np.clip(u + alpha * p, lb, ub)
            if block >= 0:
                u[block] = ub[block] if p[block] > 0 else lb[block]
                at[block] = True
            continue
        u = target
        g = M.T @ (M @ u - r)
        if E.shape[0] and F.size:
            g = g + E.T @ np.linalg.lstsq(E[:, F].T, -g[F], rcond=None)[0]
        side = np.where(u >= ub, 1.0, -1.0)
        lam = np.where(at & ~pinned, -side * g, np.inf)
        j = int(np.argmin(lam))
        tol = KKT_TOL * scale * (1.0 + np.abs(u).max() + np.abs(r).max() / np.sqrt(scale))
        if lam[j] >= -tol:
            return u, it, True
        at[j] = False
    return u, max_iter, False
