"""The convex subproblem of the offline optimum: a QP over one whole run.

Variables, stacked step by step (block k = 0..N-1 is ``[v_k, z_{k+1}]``):

* ``v_k`` (l): torque change ``du_k = diag(u_scale) v_k`` (dimensionless);
* ``z_{k+1}`` (r): state change at ``t_{k+1}`` in the tangent coordinates of
  the state manifold (``z_0 = 0``: the initial state is given).

Problem, with the cost divided by ``scale`` (the current ISE)::

    minimise   sum_{k=1..N} (h/scale) (s_k + C_k z_k)^T W (s_k + C_k z_k) + eps ||v||^2
    subject to z_{k+1} = Az_k z_k + Bz_k diag(u_scale) v_k      (k = 0..N-1)
               lo <= v <= hi                                    (torque box and trust region)

Backends: ``"riccati"`` (the default; :mod:`.riccati`: an interior-point
method whose Newton systems are Riccati recursions over the N steps, O(N)
per iteration, compiled), and the sparse references ``"clarabel"``
(interior point) and ``"osqp"`` (ADMM), both through their sparse direct APIs
on the stacked variables.  :func:`assemble` keeps the stage-wise data; the
sparse matrices are built only when a sparse backend asks for them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from . import riccati

#: Tikhonov weight on the scaled torque change (keeps the QP strictly convex in v).
REGULARIZATION = 1e-9

BACKENDS = ("riccati", "clarabel", "osqp")
#: Stopping tolerance of the Riccati interior-point method (relative duality gap and dual residual).
RICCATI_TOL = 1e-11
#: Most interior-point iterations of the Riccati backend.
RICCATI_MAX_ITER = 100


@dataclass(frozen=True, eq=False)
class RunQP:
    """The QP data stage by stage; :attr:`P`, :attr:`c`, :attr:`Aeq` are the sparse form of the solvers.

    Attributes
    ----------
    Az : ndarray, shape (N, r, r)
    Bs : ndarray, shape (N, r, l)
        ``Bz_k diag(u_scale)``.
    Hz : ndarray, shape (N, r, r)
        Hessian of the (scaled) cost in ``z_{k+1}``.
    gz : ndarray, shape (N, r)
        Its gradient at ``z = 0``.
    """

    Az: np.ndarray
    Bs: np.ndarray
    Hz: np.ndarray
    gz: np.ndarray

    @property
    def N(self):
        return self.Bs.shape[0]

    @property
    def l(self):  # noqa: E743
        return self.Bs.shape[2]

    @property
    def r(self):
        return self.Bs.shape[1]

    @cached_property
    def iv(self):
        """Indices of the v variables in x, (N l,)."""
        base = np.arange(self.N) * (self.l + self.r)
        return (base[:, None] + np.arange(self.l)).ravel()

    @cached_property
    def _sparse(self):
        return _sparse_form(self)

    @property
    def P(self):
        """Full symmetric Hessian of ``1/2 x^T P x + c^T x`` (sparse)."""
        return self._sparse[0]

    @property
    def c(self):
        return self._sparse[1]

    @property
    def Aeq(self):
        """``Aeq x = 0``: the dynamics (sparse)."""
        return self._sparse[2]

    def model_change(self, x):
        """Change of the linearized (scaled) cost at ``x``, regularization excluded."""
        Z = np.asarray(x).reshape(self.N, self.l + self.r)[:, self.l :]
        return float(0.5 * np.einsum("ki,kij,kj->", Z, self.Hz, Z) + np.sum(self.gz * Z))

    def v(self, x):
        return x[self.iv].reshape(self.N, self.l)

    def stacked(self, V, Z):
        """``x`` of inputs ``V`` (N, l) and states ``Z`` (N+1, r), ``Z[0] = 0``."""
        return np.concatenate([V, Z[1:]], axis=1).ravel()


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
    Wc = w[None, :, None] * C  # (N, l_s, r)
    Hz = (2.0 * h / scale) * np.einsum("kir,kis->krs", C, Wc)
    gz = (2.0 * h / scale) * np.einsum("kir,ki->kr", Wc, s)
    Bs = np.ascontiguousarray(Bz * u_scale[None, None, :])
    return RunQP(np.ascontiguousarray(Az), Bs, Hz, gz)


def _sparse_form(qp):
    """``(P, c, Aeq)`` of the stacked variables (block k: ``[v_k, z_{k+1}]``)."""
    N, r, l = qp.Bs.shape
    nb = l + r
    n_x = N * nb
    base = np.arange(N) * nb
    iv = qp.iv
    iz = base[:, None] + l + np.arange(r)  # z_{k+1} of block k, (N, r)
    rows = np.repeat(iz[:, :, None], r, axis=2).ravel()
    cols = np.repeat(iz[:, None, :], r, axis=1).ravel()
    P = sp.coo_matrix((qp.Hz.ravel(), (rows, cols)), shape=(n_x, n_x))
    P = (P + sp.coo_matrix((np.full(iv.size, 2.0 * REGULARIZATION), (iv, iv)), shape=(n_x, n_x))).tocsc()
    c = np.zeros(n_x)
    c[iz.ravel()] = qp.gz.ravel()
    # dynamics: z_{k+1} - Az_k z_k - Bz_k diag(u_scale) v_k = 0, rows k r .. k r + r
    eq_rows = np.arange(N * r).reshape(N, r)
    ri = [eq_rows.ravel()]
    ci = [iz.ravel()]
    vals = [np.ones(N * r)]
    ri.append(np.repeat(eq_rows[:, :, None], l, axis=2).ravel())
    ci.append(np.repeat(iv.reshape(N, l)[:, None, :], r, axis=1).ravel())
    vals.append(-qp.Bs.ravel())
    if N > 1:
        ri.append(np.repeat(eq_rows[1:, :, None], r, axis=2).ravel())
        ci.append(np.repeat(iz[:-1, None, :], r, axis=1).ravel())
        vals.append(-qp.Az[1:].ravel())
    Aeq = sp.coo_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(N * r, n_x)).tocsc()
    return P, c, Aeq


def solve(qp, lo, hi, backend="riccati", tol=1e-8):
    """Solve the QP with ``lo <= v <= hi`` (each (N l,)).

    ``tol`` is the sparse backends' tolerance; the Riccati backend stops at
    :data:`RICCATI_TOL` (its iterations are cheap).

    Returns
    -------
    x : ndarray or None
        The solution (None when the solver returned nothing usable).
    status : str
        The solver's status text.
    """
    if backend == "riccati":
        return _riccati(qp, lo, hi)
    if backend == "clarabel":
        return _clarabel(qp, lo, hi, tol)
    if backend == "osqp":
        return _osqp(qp, lo, hi, tol)
    raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")


def _riccati(qp, lo, hi):
    lo, hi = (np.ascontiguousarray(b, dtype=float).reshape(qp.N, qp.l) for b in (lo, hi))
    if not np.all(lo < hi):
        return None, "EmptyBox"
    V, Z, code, _ = riccati.interior_point(
        qp.Az, qp.Bs, qp.Hz, qp.gz, lo, hi, 2.0 * REGULARIZATION, RICCATI_TOL, RICCATI_MAX_ITER
    )
    status = riccati.STATUS[code]
    x = qp.stacked(V, Z)
    usable = code == riccati.SOLVED and np.all(np.isfinite(x))
    return (x if usable else None), status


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
