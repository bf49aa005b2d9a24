"""The CTC step's Newton-Raphson iteration and task linearization, compiled and allocation-free.

The algorithm of :meth:`dynamics.ctc.CTCStep.solve` and
:meth:`~dynamics.ctc.CTCStep.servo_sensitivity` for natural-coordinate
models with linear servo constraints, on work arrays allocated once per run
(:func:`newton_work`).  Used by the compiled closed loop
(:mod:`reduction.loop.compiled.loop`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..ctc import no_convergence_message
from ..tolerances import PHI_ROUNDOFF
from .inplace import ctc_jacobian, ctc_residual
from .lu import lu_apply, lu_factor

#: Outcome codes of :func:`newton` (messages in :func:`newton_message`).
CONVERGED, NON_FINITE, NO_CONVERGENCE, SINGULAR = 0, 1, 2, 3


def newton_work(n, m, l):
    """Work arrays of :func:`newton` and :func:`sensitivity` for a model of size (n, m, l)."""
    N = n + m + l
    return (
        np.empty(N),  # R: full residual
        np.empty((N, N)),  # J: full Jacobian
        np.empty((N, N)),  # Jr: the (reduced) Jacobian being factored
        np.empty(N),  # Rr: the (reduced) residual, then the Newton step
        np.empty(n),  # q
        np.empty(n),  # dy
        np.empty((m, n)),  # Phi
        np.empty((n, l)),  # H
        np.empty(N, dtype=np.int64),  # piv
        np.zeros((2, l)),  # tf: friction torques and slopes (when the model has friction)
    )


def newton_message(code, iterations, residual, t, max_iter):
    """The message :meth:`dynamics.ctc.CTCStep.solve` gives for a failure ``code`` at ``t`` (s)."""
    if code == NON_FINITE:
        return f"non-finite residual at t={t:.6g} s"
    if code == NO_CONVERGENCE:
        return no_convergence_message(max_iter, t, residual)
    return f"singular Newton Jacobian at t={t:.6g} s"


@njit(cache=True)
def newton(q0, y0, y, lam, u, free, S, l_c, reduced, h, P, D, model, servo, tol, max_iter, w):
    """Solve the (reduced) CTC step for ``(y, lam, u)`` in place, from their values on entry.

    Parameters
    ----------
    q0, y0 : ndarray, shape (n,)
        Measured state (m, m/s).
    y, lam, u : ndarray, shapes (n,), (m,), (l,)
        Start, overwritten by the iterate; held inputs keep their entries.
    free : ndarray of bool, shape (l,)
    S : ndarray, shape (>= l_c, l)
        Reduction matrix (its first ``l_c`` rows); unused unless ``reduced``.
    l_c : int
        Number of free inputs.
    reduced : bool
        False: the classical step (``S = I``, all inputs free).
    servo : tuple ``(G (l, n), r, c_s, bias (l,))``
        The linear servo terms at ``t_i``.
    w : tuple
        :func:`newton_work`.

    Returns
    -------
    code : int
        :data:`CONVERGED`, :data:`NON_FINITE`, :data:`NO_CONVERGENCE` or :data:`SINGULAR`.
    iterations : int
    residual : float
        The residual infinity norm at the start (what a failure's message
        names).  ``w[0]`` holds the full residual at the last iterate.
    """
    R, J, Jr, Rr, q, dy, Phi, H = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]
    piv, tf = w[8], w[9]
    G, r, c_s, bias = servo
    n, m, l = y.size, lam.size, u.size
    nm = n + m
    N = nm + l_c if reduced else nm + l
    start = 0.0
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(q0[i]))
    tol_phi = max(tol, PHI_ROUNDOFF * np.finfo(np.float64).eps * (1.0 + scale * scale) / (h * h))
    for it in range(max_iter + 1):
        ctc_residual(q0, y0, y, lam, u, h, P, D, model, G, r, c_s, bias, R, q, dy, Phi, H, tf)
        _reduce_residual(R, S, nm, l, l_c, reduced, Rr)
        norm, finite = _inf_norm(Rr, N)
        if it == 0:
            start = norm
        if not finite:
            return NON_FINITE, it, start
        if norm <= tol or (norm <= tol_phi and _rows_within(Rr, n, m, N, tol)):
            return CONVERGED, it, start
        if it == max_iter:
            return NO_CONVERGENCE, it, start
        ctc_jacobian(u, lam, y, h, P, D, model, G, q, Phi, H, tf, J)
        _reduce_jacobian(J, S, free, nm, l, l_c, reduced, Jr)
        if not lu_factor(Jr, N, piv):
            return SINGULAR, it, start
        lu_apply(Jr, N, piv, Rr)
        for i in range(n):
            y[i] -= Rr[i]
        for k in range(m):
            lam[k] -= Rr[n + k]
        c = nm
        for j in range(l):
            if free[j]:
                u[j] -= Rr[c]
                c += 1
    return NO_CONVERGENCE, max_iter, start


@njit(cache=True)
def _rows_within(Rr, n, m, N, tol):
    """Whether every row of ``Rr[:N]`` but the constraint rows ``Rr[n:n + m]`` is within ``tol``."""
    for i in range(N):
        if (i < n or i >= n + m) and abs(Rr[i]) > tol:
            return False
    return True


@njit(cache=True)
def _inf_norm(x, N):
    norm, finite = 0.0, True
    for i in range(N):
        if not np.isfinite(x[i]):
            finite = False
        norm = max(norm, abs(x[i]))
    return norm, finite


@njit(cache=True)
def _reduce_residual(R, S, nm, l, l_c, reduced, Rr):
    """``Rr = [R_56, S R_7]`` (or ``R`` when not ``reduced``)."""
    if not reduced:
        for i in range(nm + l):
            Rr[i] = R[i]
        return
    for i in range(nm):
        Rr[i] = R[i]
    for i in range(l_c):
        s = 0.0
        for j in range(l):
            s += S[i, j] * R[nm + j]
        Rr[nm + i] = s


@njit(cache=True)
def _reduce_jacobian(J, S, free, nm, l, l_c, reduced, Jr):
    """Rows ``[J_56, S J_7]`` and columns ``[y, lam, u_free]`` of ``J`` into ``Jr``."""
    N = nm + l
    if not reduced:
        for i in range(N):
            for j in range(N):
                Jr[i, j] = J[i, j]
        return
    for i in range(nm + l_c):
        c = 0
        for j in range(N):
            if j >= nm and not free[j - nm]:
                continue
            if i < nm:
                Jr[i, c] = J[i, j]
            else:
                s = 0.0
                for k in range(l):
                    s += S[i - nm, k] * J[nm + k, j]
                Jr[i, c] = s
            c += 1


@njit(cache=True)
def sensitivity(q0, y0, y, lam, u, h, P, D, model, servo, w, B, X):
    """``B = d r_s / d u`` (l, l) and ``X = J_56w^{-1} J_56u`` (n + m, l) at a step's solution; False if singular.

    ``B = -J_7w X`` with ``w = [y, lam]`` (see
    :meth:`dynamics.ctc.CTCStep.task_linearization`).
    """
    R, J, Jr, Rr, q, dy, Phi, H = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]
    piv, tf = w[8], w[9]
    G, r, c_s, bias = servo
    n, m, l = y.size, lam.size, u.size
    nm = n + m
    ctc_residual(q0, y0, y, lam, u, h, P, D, model, G, r, c_s, bias, R, q, dy, Phi, H, tf)
    ctc_jacobian(u, lam, y, h, P, D, model, G, q, Phi, H, tf, J)
    for i in range(nm):
        for j in range(nm):
            Jr[i, j] = J[i, j]
    if not lu_factor(Jr, nm, piv):
        return False
    for j in range(l):
        for i in range(nm):
            Rr[i] = J[i, nm + j]
        lu_apply(Jr, nm, piv, Rr)
        for i in range(nm):
            X[i, j] = Rr[i]
        for k in range(l):
            s = 0.0
            for i in range(nm):
                s += J[nm + k, i] * Rr[i]
            B[k, j] = -s
    return True
