"""The convex subproblem of the offline optimum: a sparse QP over one whole run.

Variables, stacked step by step (block k = 0..N-1 is ``[v_k, z_{k+1}]``):

* ``v_k`` (l): torque change ``du_k = diag(u_scale) v_k`` (dimensionless);
* ``z_{k+1}`` (r): state change at ``t_{k+1}`` in the tangent coordinates of
  the state manifold (``z_0 = 0``: the initial state is given).

Problem, with the cost divided by ``scale`` (the current ISE)::

    minimise   sum_{k=1..N} (h/scale) (s_k + C_k z_k)^T W (s_k + C_k z_k) + eps ||v||^2
    subject to z_{k+1} = Az_k z_k + Bz_k diag(u_scale) v_k      (k = 0..N-1)
               lo <= v <= hi                                    (torque box and trust region)

solved by Clarabel (interior point) or OSQP (ADMM), both through their sparse
direct APIs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: Tikhonov weight on the scaled torque change (keeps the QP strictly convex in v).
REGULARIZATION = 1e-9

BACKENDS = ("clarabel", "osqp")


@dataclass(frozen=True, eq=False)
class RunQP:
    """The QP data in the solvers' form ``1/2 x^T P x + c^T x``, ``Aeq x = 0``, ``lo <= x[iv] <= hi``."""

    P: sp.csc_matrix  # full symmetric
    c: np.ndarray
    Aeq: sp.csc_matrix
    iv: np.ndarray  # indices of the v variables in x, (N l,)
    N: int
    l: int
    r: int

    def model_change(self, x):
        """Change of the linearized (scaled) cost at ``x``, regularization excluded."""
        Pv = self.P @ x
        reg = REGULARIZATION * float(np.sum(x[self.iv] ** 2))
        return float(self.c @ x + 0.5 * x @ Pv) - reg

    def v(self, x):
        return x[self.iv].reshape(self.N, self.l)


def assemble(Az, Bz, C, s, w, h, u_scale, scale):
    """Build the QP of one SCP iteration.

    Parameters
    ----------
    Az : ndarray, shape (N, r, r)
    Bz : ndarray, shape (N, r, l)
    C : ndarray, shape (N, l_s, r)
        ``d s_k / d z_k`` at ``t_k``, k = 1..N.
    s : ndarray, shape (N, l_s)
        Servo errors at ``t_1..t_N`` (m).
    w : ndarray, shape (l_s,)
    h : float
    u_scale : ndarray, shape (l,)
    scale : float
        Divides the cost (the current ISE).
    """
    N, r, l = Bz.shape
    nb = l + r
    n_x = N * nb
    base = np.arange(N) * nb
    iv = (base[:, None] + np.arange(l)).ravel()
    iz = base[:, None] + l + np.arange(r)  # z_{k+1} of block k, (N, r)
    # objective: z_{k+1} of block k carries the error at t_{k+1}
    Wc = w[None, :, None] * C  # (N, l_s, r)
    Hz = (2.0 * h / scale) * np.einsum("kir,kis->krs", C, Wc)
    gz = (2.0 * h / scale) * np.einsum("kir,ki->kr", Wc, s)
    rows = np.repeat(iz[:, :, None], r, axis=2).ravel()
    cols = np.repeat(iz[:, None, :], r, axis=1).ravel()
    P = sp.coo_matrix((Hz.ravel(), (rows, cols)), shape=(n_x, n_x))
    P = (P + sp.coo_matrix((np.full(iv.size, 2.0 * REGULARIZATION), (iv, iv)), shape=(n_x, n_x))).tocsc()
    c = np.zeros(n_x)
    c[iz.ravel()] = gz.ravel()
    # dynamics: z_{k+1} - Az_k z_k - Bz_k diag(u_scale) v_k = 0, rows k r .. k r + r
    eq_rows = np.arange(N * r).reshape(N, r)
    ri = [eq_rows.ravel()]
    ci = [iz.ravel()]
    vals = [np.ones(N * r)]
    Bs = Bz * u_scale[None, None, :]
    ri.append(np.repeat(eq_rows[:, :, None], l, axis=2).ravel())
    ci.append(np.repeat(iv.reshape(N, l)[:, None, :], r, axis=1).ravel())
    vals.append(-Bs.ravel())
    if N > 1:
        ri.append(np.repeat(eq_rows[1:, :, None], r, axis=2).ravel())
        ci.append(np.repeat(iz[:-1, None, :], r, axis=1).ravel())
        vals.append(-Az[1:].ravel())
    Aeq = sp.coo_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(N * r, n_x)).tocsc()
    return RunQP(P, c, Aeq, iv, N, l, r)


def solve(qp, lo, hi, backend="clarabel", tol=1e-8):
    """Solve the QP with ``lo <= v <= hi`` (each (N l,)).

    Returns
    -------
    x : ndarray or None
        The solution (None when the solver returned nothing usable).
    status : str
        The solver's status text.
    """
    if backend == "clarabel":
        return _clarabel(qp, lo, hi, tol)
    if backend == "osqp":
        return _osqp(qp, lo, hi, tol)
    raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")


def _box_rows(qp):
    n_v = qp.iv.size
    n_x = qp.P.shape[0]
    return sp.csc_matrix((np.ones(n_v), (np.arange(n_v), qp.iv)), shape=(n_v, n_x))


def _clarabel(qp, lo, hi, tol):
    import clarabel

    S = _box_rows(qp)
    A = sp.vstack([qp.Aeq, S, -S], format="csc")
    b = np.concatenate([np.zeros(qp.Aeq.shape[0]), hi, -lo])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = tol
    settings.tol_feas = tol
    settings.max_iter = 200
    cones = [clarabel.ZeroConeT(qp.Aeq.shape[0]), clarabel.NonnegativeConeT(2 * S.shape[0])]
    solver = clarabel.DefaultSolver(sp.triu(qp.P, format="csc"), qp.c, A, b, cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    x = np.asarray(sol.x, dtype=float)
    usable = status in ("Solved", "AlmostSolved") and x.size == qp.c.size and np.all(np.isfinite(x))
    return (x if usable else None), status


def _osqp(qp, lo, hi, tol):
    import osqp

    S = _box_rows(qp)
    A = sp.vstack([qp.Aeq, S], format="csc")
    n_eq = qp.Aeq.shape[0]
    lower = np.concatenate([np.zeros(n_eq), lo])
    upper = np.concatenate([np.zeros(n_eq), hi])
    prob = osqp.OSQP()
    prob.setup(
        sp.triu(qp.P, format="csc"),
        qp.c,
        A,
        lower,
        upper,
        eps_abs=tol,
        eps_rel=tol,
        polishing=True,
        verbose=False,
        max_iter=200_000,
    )
    res = prob.solve(raise_error=False)
    status = str(res.info.status)
    x = None if res.x is None else np.asarray(res.x, dtype=float)
    usable = status.startswith("solved") and x is not None and np.all(np.isfinite(x))
    return (x if usable else None), status
