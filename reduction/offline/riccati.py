"""The offline optimum's QP by a Riccati-recursion interior-point method (numba).

The QP of :mod:`.qp` is a box-constrained linear-quadratic optimal-control
problem over the N steps of a run::

    minimise   sum_k 1/2 z_{k+1}^T Hz_k z_{k+1} + gz_k^T z_{k+1} + (rho/2) ||v_k||^2
    subject to z_{k+1} = Az_k z_k + Bs_k v_k,   z_0 = 0,   lo_k <= v_k <= hi_k

with ``Bs_k = Bz_k diag(u_scale)`` and ``rho = 2 REGULARIZATION``.  The states
follow from the inputs by the dynamics, so the iterate is ``v`` alone, kept
strictly inside the box, with the box's slacks ``t_lo = v - lo``,
``t_hi = hi - v`` and their multipliers ``y_lo``, ``y_hi``; ``z`` is the
rollout of ``v``.  Primal-dual Mehrotra predictor-corrector: each Newton
system ``(H + D) dv = -g`` (``H`` the cost's Hessian in ``v``, ``D`` the
diagonal ``y_lo / t_lo + y_hi / t_hi``) is the equality-constrained LQ
problem in ``(dz, dv)`` with input weight ``rho I + D``, solved by a backward
Riccati recursion (the factorization: per step a Cholesky factor of
``Quu_k`` (l, l) and the gain ``K_k`` (l, r)) and a forward rollout, O(N)
work; predictor, corrector and up to :data:`CORRECTORS` of Gondzio's
centrality correctors (taken while the step stays short) share the factorization.

Stops when the duality gap ``sum(t y)`` and the dual residual
``||grad F - y_lo + y_hi||_inf`` are below ``tol`` times
``1 + |F|`` and ``1 + ||grad F||_inf``.

The factorization depends on the iterate (through ``D``), so nothing of it
carries over from one QP to the next; the offline optimum keeps the QP's
data (linearization, ``Hz``, ``gz``) over a rejected trust-region step, whose
QP differs only in the box.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Status codes of :func:`interior_point`.
SOLVED, MAX_ITERATIONS, NUMERICAL_ERROR = 0, 1, 2
STATUS = {SOLVED: "Solved", MAX_ITERATIONS: "MaxIterations", NUMERICAL_ERROR: "NumericalError"}
#: Fraction of the box width between the start and the nearer bound.
START_MARGIN = 0.1
#: Fraction of the way to the boundary a step may go.
STEP_FRACTION = 0.99
#: Most centrality correctors per iteration (each one more solve with the iteration's factorization).
CORRECTORS = 2


@njit(cache=True)
def _cholesky(A, L):
    """Lower Cholesky factor of the small SPD ``A`` into ``L``; False if not positive definite."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def _cholesky_solve(L, b, x):
    """``x = -(L L^T)^{-1} b``."""
    n = b.size
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    for i in range(n):
        x[i] = -x[i]


@njit(cache=True)
def rollout(Az, Bs, v, z):
    """``z[k+1] = Az[k] z[k] + Bs[k] v[k]``, ``z[0] = 0``; ``z`` (N+1, r) in place."""
    N, r, l = Bs.shape
    z[0] = 0.0
    for k in range(N):
        for i in range(r):
            s = 0.0
            for j in range(r):
                s += Az[k, i, j] * z[k, j]
            for j in range(l):
                s += Bs[k, i, j] * v[k, j]
            z[k + 1, i] = s


@njit(cache=True)
def stage_gradient(Hz, gz, z, a):
    """``a[k] = Hz[k] z[k+1] + gz[k]``: the cost's gradient in ``z_{k+1}`` (N, r), in place."""
    N, r = gz.shape
    for k in range(N):
        for i in range(r):
            s = gz[k, i]
            for j in range(r):
                s += Hz[k, i, j] * z[k + 1, j]
            a[k, i] = s


@njit(cache=True)
def input_gradient(Az, Bs, a, b, grad):
    """``grad[k] = b[k] + Bs[k]^T lam_{k+1}`` with the adjoint ``lam_{k+1} = a[k] + Az[k+1]^T lam_{k+2}``."""
    N, r, l = Bs.shape
    lam = np.zeros(r)
    nxt = np.zeros(r)
    for k in range(N - 1, -1, -1):
        for i in range(r):
            s = a[k, i]
            if k + 1 < N:
                for j in range(r):
                    s += Az[k + 1, j, i] * nxt[j]
            lam[i] = s
        for i in range(l):
            s = b[k, i]
            for j in range(r):
                s += Bs[k, j, i] * lam[j]
            grad[k, i] = s
        nxt[:] = lam


@njit(cache=True)
def _mul(A, B, C):
    """``C = A B`` (small dense, in place)."""
    n, p, inner = C.shape[0], C.shape[1], A.shape[1]
    for i in range(n):
        for j in range(p):
            C[i, j] = 0.0
        for m in range(inner):
            a = A[i, m]
            for j in range(p):
                C[i, j] += a * B[m, j]


@njit(cache=True)
def _mul_t(A, B, C):
    """``C = A^T B`` (small dense, in place)."""
    n, p, inner = C.shape[0], C.shape[1], A.shape[0]
    for i in range(n):
        for j in range(p):
            C[i, j] = 0.0
    for m in range(inner):
        for i in range(n):
            a = A[m, i]
            for j in range(p):
                C[i, j] += a * B[m, j]


@njit(cache=True)
def factor(Az, Bs, Hz, R, K, L):
    """Backward Riccati recursion of the LQ problem with input weights ``diag(R[k])``.

    Fills ``L[k]`` (l, l), the Cholesky factor of ``Quu_k = diag(R_k) + Bs_k^T P_{k+1} Bs_k``,
    and ``K[k]`` (l, r) ``= -Quu_k^{-1} Bs_k^T P_{k+1} Az_k`` (k >= 1; ``z_0`` is fixed), with
    ``P_k = Hz_{k-1} + Az_k^T P_{k+1} Az_k + Qux_k^T K_k`` from ``P_N = Hz_{N-1}``.
    Returns False if a ``Quu_k`` is not positive definite.
    """
    N, r, l = Bs.shape
    P = Hz[N - 1].copy()
    PB, PA, Pn = np.empty((r, l)), np.empty((r, r)), np.empty((r, r))
    Quu, Qux = np.empty((l, l)), np.empty((l, r))
    for k in range(N - 1, -1, -1):
        _mul(P, Bs[k], PB)
        _mul_t(Bs[k], PB, Quu)
        for i in range(l):
            Quu[i, i] += R[k, i]
        if not _cholesky(Quu, L[k]):
            return False
        if k == 0:
            break
        _mul(P, Az[k], PA)
        _mul_t(Bs[k], PA, Qux)
        for j in range(r):  # K[k] = -L^{-T} L^{-1} Qux, column by column
            for i in range(l):
                s = Qux[i, j]
                for m in range(i):
                    s -= L[k, i, m] * K[k, m, j]
                K[k, i, j] = s / L[k, i, i]
            for i in range(l - 1, -1, -1):
                s = K[k, i, j]
                for m in range(i + 1, l):
                    s -= L[k, m, i] * K[k, m, j]
                K[k, i, j] = s / L[k, i, i]
            for i in range(l):
                K[k, i, j] = -K[k, i, j]
        _mul_t(Az[k], PA, Pn)
        for i in range(r):
            for j in range(r):
                s = Hz[k - 1, i, j] + Pn[i, j]
                for m in range(l):
                    s += Qux[m, i] * K[k, m, j]
                PA[i, j] = s
        for i in range(r):
            for j in range(r):
                P[i, j] = 0.5 * (PA[i, j] + PA[j, i])
    K[0] = 0.0
    return True


@njit(cache=True)
def solve_lq(Az, Bs, K, L, a, b, dv, dz):
    """The factored LQ problem with linear terms ``a[k]`` on ``dz_{k+1}`` and ``b[k]`` on ``dv_k``.

    Backward: ``qu_k = b_k + Bs_k^T p_{k+1}``, feedforward ``kff_k = -Quu_k^{-1} qu_k``,
    ``p_k = a_{k-1} + Az_k^T p_{k+1} + K_k^T qu_k``; forward: ``dv_k = K_k dz_k + kff_k``,
    ``dz_{k+1} = Az_k dz_k + Bs_k dv_k``.  ``dv`` (N, l) and ``dz`` (N+1, r) in place.
    """
    N, r, l = Bs.shape
    p, pn = a[N - 1].copy(), np.empty(r)
    qu = np.empty(l)
    for k in range(N - 1, -1, -1):
        for i in range(l):
            s = b[k, i]
            for j in range(r):
                s += Bs[k, j, i] * p[j]
            qu[i] = s
        _cholesky_solve(L[k], qu, dv[k])  # the feedforward, kept in dv until the forward pass
        if k > 0:
            for i in range(r):
                s = a[k - 1, i]
                for j in range(r):
                    s += Az[k, j, i] * p[j]
                for j in range(l):
                    s += K[k, j, i] * qu[j]
                pn[i] = s
            p[:] = pn
    dz[0] = 0.0
    for k in range(N):
        for i in range(l):
            s = dv[k, i]
            for j in range(r):
                s += K[k, i, j] * dz[k, j]
            dv[k, i] = s
        for i in range(r):
            s = 0.0
            for j in range(r):
                s += Az[k, i, j] * dz[k, j]
            for j in range(l):
                s += Bs[k, i, j] * dv[k, j]
            dz[k + 1, i] = s


@njit(cache=True)
def _max_step(x, dx, fraction):
    """Largest ``alpha <= 1`` with ``x + alpha dx >= (1 - fraction) x`` (x > 0)."""
    alpha = 1.0
    for i in range(x.size):
        if dx[i] < 0.0:
            alpha = min(alpha, -fraction * x[i] / dx[i])
    return alpha


@njit(cache=True)
def _step(t_lo, t_hi, y_lo, y_hi, dv, rc_lo, rc_hi, fraction):
    """Multiplier steps of ``dv`` (flat) and the common step length; ``(dy_lo, dy_hi, alpha)``."""
    dy_lo = (rc_lo - y_lo * dv) / t_lo
    dy_hi = (rc_hi + y_hi * dv) / t_hi
    alpha = min(_max_step(t_lo, dv, fraction), _max_step(t_hi, -dv, fraction))
    alpha = min(alpha, _max_step(y_lo, dy_lo, fraction), _max_step(y_hi, dy_hi, fraction))
    return dy_lo, dy_hi, alpha


@njit(cache=True)
def _evaluate(Az, Bs, Hz, gz, rho, v, z, a, grad):
    """Rollout of ``v`` (N, l) into ``z``, the gradients ``a`` (in z) and ``grad`` (in v); returns the cost."""
    rollout(Az, Bs, v, z)
    stage_gradient(Hz, gz, z, a)
    input_gradient(Az, Bs, a, rho * v, grad)
    N, r = gz.shape
    cost = 0.5 * rho * np.sum(v * v)
    for k in range(N):
        for i in range(r):
            cost += 0.5 * (a[k, i] + gz[k, i]) * z[k + 1, i]
    return cost


@njit(cache=True)
def _newton(Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc_lo, rc_hi, dv):
    """The factored Newton system's ``dv`` (flat, in place) for the complementarity terms ``rc_lo``, ``rc_hi``."""
    N, r, l = Bs.shape
    b = rho * v - y_lo + y_hi - rc_lo / t_lo + rc_hi / t_hi
    solve_lq(Az, Bs, K, L, a, b.reshape(N, l), dv.reshape(N, l), dz)


@njit(cache=True)
def _centrality(Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc_lo, rc_hi, dv, dy_lo, dy_hi, alpha, target):
    """One of Gondzio's centrality correctors: ``(dv, dy_lo, dy_hi, alpha, better)``.

    At a longer trial step, the complementarity products outside
    ``[0.1, 10] target`` are pulled back into it by one more solve with the
    same factorization; the corrected direction is kept if it allows a longer step.
    """
    trial = min(1.0, 1.5 * alpha + 0.1)
    p_lo = (t_lo + trial * dv) * (y_lo + trial * dy_lo)
    p_hi = (t_hi - trial * dv) * (y_hi + trial * dy_hi)
    c_lo = np.maximum(np.minimum(p_lo, 10.0 * target), 0.1 * target) - p_lo
    c_hi = np.maximum(np.minimum(p_hi, 10.0 * target), 0.1 * target) - p_hi
    c_lo, c_hi = np.maximum(c_lo, -10.0 * target), np.maximum(c_hi, -10.0 * target)
    rc2_lo, rc2_hi = rc_lo + c_lo, rc_hi + c_hi
    dv2 = np.empty_like(dv)
    _newton(Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc2_lo, rc2_hi, dv2)
    dy2_lo, dy2_hi, alpha2 = _step(t_lo, t_hi, y_lo, y_hi, dv2, rc2_lo, rc2_hi, STEP_FRACTION)
    if alpha2 >= 1.01 * alpha:
        rc_lo[:] = rc2_lo
        rc_hi[:] = rc2_hi
        return dv2, dy2_lo, dy2_hi, alpha2, True
    return dv, dy_lo, dy_hi, alpha, False


@njit(cache=True)
def interior_point(Az, Bs, Hz, gz, lo, hi, rho, tol, max_iter):
    """Mehrotra predictor-corrector on the LQ problem of the module text.

    Parameters
    ----------
    Az : ndarray, shape (N, r, r)
    Bs : ndarray, shape (N, r, l)
    Hz : ndarray, shape (N, r, r)
        Symmetric positive semidefinite.
    gz : ndarray, shape (N, r)
    lo, hi : ndarray, shape (N, l)
        The box, ``lo < hi``.
    rho : float
        Input weight (> 0).
    tol : float
    max_iter : int

    Returns
    -------
    v : ndarray, shape (N, l)
    z : ndarray, shape (N+1, r)
        The rollout of ``v``.
    status : int
        :data:`SOLVED`, :data:`MAX_ITERATIONS` or :data:`NUMERICAL_ERROR`.
    iterations : int
    """
    N, r, l = Bs.shape
    n_v = N * l
    lo_f, hi_f = lo.copy().reshape(n_v), hi.copy().reshape(n_v)
    width = hi_f - lo_f
    v = np.minimum(np.maximum(0.0, lo_f + START_MARGIN * width), hi_f - START_MARGIN * width)
    t_lo, t_hi = v - lo_f, hi_f - v
    y_lo, y_hi = np.ones(n_v), np.ones(n_v)
    z, a, dz = np.zeros((N + 1, r)), np.empty((N, r)), np.empty((N + 1, r))
    grad, dv = np.empty(n_v), np.empty(n_v)
    K, L = np.zeros((N, l, r)), np.zeros((N, l, l))
    for it in range(max_iter + 1):
        cost = _evaluate(Az, Bs, Hz, gz, rho, v.reshape(N, l), z, a, grad.reshape(N, l))
        rd = grad - y_lo + y_hi
        gap = np.dot(t_lo, y_lo) + np.dot(t_hi, y_hi)
        if not (np.isfinite(cost) and np.isfinite(gap)):
            return v.reshape(N, l), z, NUMERICAL_ERROR, it
        if gap <= tol * (1.0 + abs(cost)) and np.max(np.abs(rd)) <= tol * (1.0 + np.max(np.abs(grad))):
            return v.reshape(N, l), z, SOLVED, it
        if it == max_iter:
            break
        mu = gap / (2 * n_v)
        if not factor(Az, Bs, Hz, (rho + y_lo / t_lo + y_hi / t_hi).reshape(N, l), K, L):
            return v.reshape(N, l), z, NUMERICAL_ERROR, it
        rc_lo, rc_hi = -t_lo * y_lo, -t_hi * y_hi  # predictor: the affine-scaling direction
        _newton(Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc_lo, rc_hi, dv)
        dy_lo, dy_hi, alpha = _step(t_lo, t_hi, y_lo, y_hi, dv, rc_lo, rc_hi, 1.0)
        mu_aff = np.dot(t_lo + alpha * dv, y_lo + alpha * dy_lo) + np.dot(t_hi - alpha * dv, y_hi + alpha * dy_hi)
        sigma = (mu_aff / (2 * n_v) / mu) ** 3
        rc_lo = rc_lo + sigma * mu - dv * dy_lo  # corrector: centring and the second-order term
        rc_hi = rc_hi + sigma * mu + dv * dy_hi
        _newton(Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc_lo, rc_hi, dv)
        dy_lo, dy_hi, alpha = _step(t_lo, t_hi, y_lo, y_hi, dv, rc_lo, rc_hi, STEP_FRACTION)
        for _ in range(CORRECTORS):
            if alpha >= 0.9:
                break
            dv, dy_lo, dy_hi, alpha, better = _centrality(
                Az, Bs, K, L, a, dz, rho, v, y_lo, y_hi, t_lo, t_hi, rc_lo, rc_hi, dv, dy_lo, dy_hi, alpha, sigma * mu
            )
            if not better:
                break
        v += alpha * dv
        t_lo += alpha * dv
        t_hi -= alpha * dv
        y_lo += alpha * dy_lo
        y_hi += alpha * dy_hi
    return v.reshape(N, l), z, MAX_ITERATIONS, max_iter
