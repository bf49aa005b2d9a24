"""The prediction model of ``mpc`` and its condensed box QP (pure algebra, no solver).

Servo-error dynamics over a horizon of ``K = N + 1`` equal blocks of length
``Delta`` (PREDICTIVE.md, "mpc").  Per servo row j the state is
``X_j = (e_j, edot_j)`` (m, m/s); in block k the torque ``u_k`` (l,) is held
(zero-order hold) and the servo acceleration is

    edd_k = A_k (u_k - u_ref,k) + d0                               (m/s^2)

with ``A_k = B_ref(tau_k) / kappa``, ``A_0 = B / kappa`` and the offset
``d0 = edd* - A_0 (u* - u_ref,0)``, so that ``u_0 = u*`` predicts the error
acceleration ``edd*`` of the current CTC step (:class:`reduction.mpc.MPC`
builds the model from a task).  In this code eq. 7's residual R7 is divided
by h, so ``B = dR7/du`` is in (m/s^2)/(N m) and ``A = B / kappa``;
PREDICTIVE.md's ``B / (h kappa)`` refers to the unscaled eq. 7 (checked
against the plant in ``tests/reduction/test_mpc.py``).

Each row is a double integrator, discretized exactly over a block by the
matrix exponential of the augmented matrix ``[[0, 1, 0], [0, 0, 1], [0, 0, 0]]``.
Stacking the states after each block, ``X = [X_1; ...; X_K]`` with
``X_k = (e_k (l), edot_k (l))``, gives the condensed form ``X = Gamma U + b``
in the stacked torques ``U = [u_0; ...; u_{K-1}]``, and the cost

    sum_k X_k^T Q_k X_k + r sum_k ||u_k - u_ref,k||^2,
    Q_k = diag(W, q_v W), times q_T on the last block,

becomes ``1/2 U^T P U + q^T U + const`` over the box ``lb <= U <= ub``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True, eq=False)
class BlockModel:
    """The servo-error dynamics over the horizon.

    Attributes
    ----------
    delta : float
        Block length (s).
    A : ndarray, shape (K, l, l)
        Servo acceleration per torque deviation in each block ((m/s^2)/(N m)).
    u_ref : ndarray, shape (K, l)
        Nominal torque of each block (N m).
    d0 : ndarray, shape (l,)
        Acceleration offset, constant over the horizon (m/s^2).
    e0, edot0 : ndarray, shape (l,)
        Initial servo error (m) and rate (m/s).
    """

    delta: float
    A: np.ndarray
    u_ref: np.ndarray
    d0: np.ndarray
    e0: np.ndarray
    edot0: np.ndarray

    @property
    def K(self) -> int:
        return self.u_ref.shape[0]

    @property
    def l(self) -> int:
        return self.u_ref.shape[1]

    def accelerations(self, U):
        """``edd_k`` (K, l) of torques ``U`` (K, l) or stacked (K l,)."""
        Z = np.reshape(U, (self.K, self.l)) - self.u_ref
        return np.einsum("kab,kb->ka", self.A, Z) + self.d0


@lru_cache(maxsize=16)
def zoh(delta):
    """``(Ad (2, 2), Bd (2,))`` of the double integrator over ``delta`` (s), by ``expm``."""
    from scipy.linalg import expm  # SciPy at the first plan, not when the registry loads the strategies

    aug = np.zeros((3, 3))
    aug[0, 1] = aug[1, 2] = 1.0
    E = expm(aug * float(delta))
    return E[:2, :2], E[:2, 2]


@lru_cache(maxsize=16)
def propagation(K, delta):
    """Block propagation of one double integrator.

    Returns ``(F, L)``: ``F`` (K, 2, 2) and ``L`` (K, 2, K) with the state
    after block k ``x_{k+1} = F[k] x_0 + L[k] w``, ``w`` (K,) the block
    accelerations (``L[k, :, i] = 0`` for ``i > k``).
    """
    Ad, Bd = zoh(delta)
    F, L = np.zeros((K, 2, 2)), np.zeros((K, 2, K))
    power = np.eye(2)
    for k in range(K):
        F[k] = Ad @ power  # Ad^(k+1)
        power = F[k]
    for k in range(K):
        for i in range(k + 1):
            L[k, :, i] = np.linalg.matrix_power(Ad, k - i) @ Bd
    F.setflags(write=False)
    L.setflags(write=False)
    return F, L


def condense(model: BlockModel):
    """``X = Gamma U + b`` of the block model.

    Returns
    -------
    Gamma : ndarray, shape (2 l K, l K)
    b : ndarray, shape (2 l K,)
        Rows ordered ``[e_1, edot_1, e_2, edot_2, ...]`` (each l rows),
        columns ``[u_0, u_1, ...]`` (each l).
    """
    K, l = model.K, model.l
    F, L = propagation(K, model.delta)
    # Gamma[k, s, a, i, c] = L[k, s, i] A_i[a, c]  (s: e or edot, a: servo row)
    Gamma = np.einsum("ksi,iac->ksaic", L, model.A).reshape(2 * l * K, l * K)
    x0 = np.stack([model.e0, model.edot0])  # (2, l)
    w_const = model.d0 - np.einsum("kab,kb->ka", model.A, model.u_ref)  # (K, l)
    b = np.einsum("kst,ta->ksa", F, x0) + np.einsum("ksi,ia->ksa", L, w_const)
    return Gamma, b.reshape(-1)


def state_weights(K, weights, q_v, q_T):
    """Diagonal (2 l K,) of the state weight: ``diag(W, q_v W)`` per block, times ``q_T`` on the last."""
    w = np.asarray(weights, dtype=float)
    per_block = np.tile(np.concatenate([w, q_v * w]), (K, 1))
    per_block[-1] *= q_T
    return per_block.reshape(-1)


def box_qp(model: BlockModel, weights, q_v, q_T, r, lower, upper):
    """The condensed QP ``min 1/2 U^T P U + q^T U, lb <= U <= ub`` of the horizon cost.

    Parameters
    ----------
    model : BlockModel
    weights : ndarray, shape (l,)
        W, the servo row weights (>= 0).
    q_v : float
        Rate weight relative to the error (s^2).
    q_T : float
        Factor of the last block's state weight.
    r : float
        Torque weight on ``||u_k - u_ref,k||^2`` (m^2 / (N m)^2).
    lower, upper : ndarray, shape (l,)
        Torque bounds (N m).

    Returns
    -------
    P : ndarray, shape (l K, l K)
        ``2 (Gamma^T Qbar Gamma + r I)`` (:func:`condense`, :func:`state_weights`).
    q : ndarray, shape (l K,)
        ``2 (Gamma^T Qbar b - r U_ref)``.
    lb, ub : ndarray, shape (l K,)

    Each servo row is a double integrator driven by its own block
    accelerations ``w_j`` (K,), so the state cost of row j is
    ``w_j^T M w_j + 2 z_j^T w_j + const`` with ``M`` (K, K) fixed by
    (K, Delta, q_v, q_T); :func:`acceleration_qp` assembles P and q from it
    without forming Gamma.
    """
    M, Zx = _error_weights(model.K, float(model.delta), float(q_v), float(q_T))
    P, q = acceleration_qp(model, weights, M, Zx, r)
    return P, q, np.tile(lower, model.K), np.tile(upper, model.K)


def residual_qp(model: BlockModel, weights, P_gain, D_gain, h, r):
    """``(P, q)`` of the predicted eq.-7 residuals: ``sum_k ||W^(1/2) rho_k||^2 + r sum_k ||u_k - u_ref,k||^2``.

    ``rho_k = edd_k - a(X_k)`` is block k's acceleration minus the one the CTC
    law commands from the block's initial state ``X_k``,
    ``a(e, edot) = -(D edot + P (e + h edot)) / kappa`` (zero in block 0 at
    ``u*``); it is eq. 7's servo residual divided by kappa.  Per row,
    ``rho_j = T w_j + T_x x0_j`` with T (K, K) lower triangular.
    """
    M, Zx = _residual_weights(model.K, float(model.delta), float(P_gain), float(D_gain), float(h))
    return acceleration_qp(model, weights, M, Zx, r)


def acceleration_qp(model: BlockModel, weights, M, Zx, r):
    """``(P, q)`` of ``sum_j W_j (w_j^T M w_j + 2 (Zx x0_j)^T w_j) + r ||U - U_ref||^2``.

    ``w_j = (A_k[j] (u_k - u_ref,k) + d0_j)_k`` (K,) are row j's block
    accelerations, ``x0_j = (e0_j, edot0_j)``; M (K, K), Zx (K, 2).
    """
    K, l = model.K, model.l
    w = np.asarray(weights, dtype=float)
    Y = model.A.transpose(1, 0, 2).reshape(l, K * l)  # Y[j, (k, c)] = A_k[j, c]
    Mk = np.repeat(np.repeat(M, l, axis=0), l, axis=1)  # M[k, i] on each (l, l) block
    P = 2.0 * (Mk * (Y.T @ (w[:, None] * Y)))
    P[np.diag_indices_from(P)] += 2.0 * r
    c = model.d0 - np.einsum("kab,kb->ka", model.A, model.u_ref)  # (K, l): w = Y U + c
    g = M @ c + Zx @ np.stack([model.e0, model.edot0])  # (K, l)
    q = 2.0 * np.einsum("kac,ka->kc", model.A, g * w).reshape(-1) - 2.0 * r * model.u_ref.reshape(-1)
    return P, q


@lru_cache(maxsize=32)
def _error_weights(K, delta, q_v, q_T):
    """``M = Le^T F Le + q_v Lv^T F Lv`` and ``Zx = Le^T F Fe + q_v Lv^T F Fv`` (F = diag(1, .., 1, q_T))."""
    Fx, L = propagation(K, delta)
    f = np.ones(K)
    f[-1] = q_T
    Le, Lv = L[:, 0, :], L[:, 1, :]
    M = Le.T @ (f[:, None] * Le) + q_v * (Lv.T @ (f[:, None] * Lv))
    Zx = Le.T @ (f[:, None] * Fx[:, 0, :]) + q_v * (Lv.T @ (f[:, None] * Fx[:, 1, :]))
    return _frozen(0.5 * (M + M.T)), _frozen(Zx)


@lru_cache(maxsize=32)
def _residual_weights(K, delta, P_gain, D_gain, h):
    """``M = T^T T``, ``Zx = T^T T_x`` of ``rho = T w + T_x x0`` (one row)."""
    Fx, L = propagation(K, delta)
    kappa = 1.0 + h * D_gain + h * h * P_gain
    c_e, c_v = -P_gain / kappa, -(P_gain * h + D_gain) / kappa
    start_L = np.zeros((K, 2, K))  # the state at each block's start: x0, then after block k - 1
    start_L[1:] = L[:-1]
    start_F = np.concatenate([np.eye(2)[None], Fx[:-1]])
    T = np.eye(K) - (c_e * start_L[:, 0] + c_v * start_L[:, 1])
    Tx = -(c_e * start_F[:, 0] + c_v * start_F[:, 1])
    M = T.T @ T
    return _frozen(0.5 * (M + M.T)), _frozen(T.T @ Tx)


def _frozen(a):
    a.setflags(write=False)
    return a


def cost(model: BlockModel, U, weights, q_v, q_T, r):
    """The horizon cost of torques ``U`` by simulating the block model (no condensing)."""
    X = simulate_blocks(model, U)  # (K, 2, l)
    qbar = state_weights(model.K, weights, q_v, q_T).reshape(model.K, 2, model.l)
    Z = np.reshape(U, (model.K, model.l)) - model.u_ref
    return float(np.sum(qbar * X * X) + r * np.sum(Z * Z))


def simulate_blocks(model: BlockModel, U):
    """States after each block, (K, 2, l) ``[e_k+1; edot_k+1]``, stepping the exact ZOH block by block."""
    Ad, Bd = zoh(model.delta)
    x = np.stack([model.e0, model.edot0]).astype(float)
    out = np.empty((model.K, 2, model.l))
    for k, w in enumerate(model.accelerations(U)):
        x = Ad @ x + np.outer(Bd, w)
        out[k] = x
    return out


def unconstrained_torques(model: BlockModel, P, D, u_star):
    """The gate's prediction: torques (K, l) the unconstrained CTC would need over the horizon.

    The unconstrained CTC makes every servo row decay as
    ``edd = -(P e + D edot)`` from ``(e0, edot0)``.  At each block start
    ``tau_k = k Delta`` the torque giving that acceleration in the block
    model is ``u_k = u_ref,k + A_k^{-1} (edd(tau_k) - d0)``; ``u_0 = u*`` (the
    current step's, exactly).  A singular ``A_k`` gives NaN.
    """
    K = model.K
    Phi = closed_loop(float(P), float(D), model.delta, K)[1:]  # (K-1, 2, 2)
    x0 = np.stack([model.e0, model.edot0])  # (2, l)
    e, edot = np.einsum("kst,ta->ska", Phi, x0)
    edd = -(P * e + D * edot)  # (K-1, l)
    try:
        dev = np.linalg.solve(model.A[1:], (edd - model.d0)[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.full((K, model.l), np.nan)
    return np.vstack([u_star[None, :], model.u_ref[1:] + dev])


@lru_cache(maxsize=16)
def closed_loop(P, D, delta, K):
    """``expm(Acl k Delta)`` (K, 2, 2), k = 0..K-1, of ``edd = -(P e + D edot)``."""
    from scipy.linalg import expm

    step = expm(np.array([[0.0, 1.0], [-P, -D]]) * delta)
    out = np.empty((K, 2, 2))
    out[0] = np.eye(2)
    for k in range(1, K):
        out[k] = step @ out[k - 1]
    out.setflags(write=False)
    return out


def restrict(P, q, U0, N):
    """The QP in ``t`` of ``U = U0 + N t``: ``(N^T P N, N^T (P U0 + q))``."""
    PN = P @ N
    return N.T @ PN, N.T @ (P @ U0 + q)


def hyperplane_segments(a, c, u_ref, lower, upper):
    """Per block, the torques with ``a_k . (u_k - u_ref,k) = c_k`` inside the box, for l = 2.

    Parameters
    ----------
    a : ndarray, shape (K, 2)
        Row of ``A_k`` of the priority servo row.
    c : ndarray, shape (K,)
    u_ref : ndarray, shape (K, 2)
    lower, upper : ndarray, shape (2,)

    Returns
    -------
    U0 : ndarray, shape (2 K,)
        A point of each line (the one nearest to ``u_ref,k``).
    N : ndarray, shape (2 K, K)
        Block-diagonal unit directions of the lines.
    tlo, thi : ndarray, shape (K,)
        The segment inside the box: ``U0 + N t`` with ``tlo <= t <= thi``
        (equal where the line only touches the box).
    """
    K = a.shape[0]
    norm2 = np.einsum("ka,ka->k", a, a)
    p = u_ref + a * (c / norm2)[:, None]
    n = np.stack([-a[:, 1], a[:, 0]], axis=1) / np.sqrt(norm2)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lower - p) / n, (upper - p) / n
    lo = np.where(np.abs(n) > 1e-14, np.minimum(t1, t2), -np.inf).max(axis=1)
    hi = np.where(np.abs(n) > 1e-14, np.maximum(t1, t2), np.inf).min(axis=1)
    mid = 0.5 * (lo + hi)
    lo, hi = np.where(lo > hi, mid, lo), np.where(lo > hi, mid, hi)
    N = np.zeros((2 * K, K))
    N[2 * np.arange(K), np.arange(K)] = n[:, 0]
    N[2 * np.arange(K) + 1, np.arange(K)] = n[:, 1]
    return p.reshape(-1), N, lo, hi


def box_qp_active_set(P, q, lb, ub, x0, max_iter=60):
    """Solve the box QP by the primal active-set method from a warm start; ``None`` if it fails.

    From the feasible ``x0`` (k,) with the variables at a bound as working
    set: solve the free variables' equations with the working set at its
    bounds; if the solution leaves the box, step to the first bound on the
    way and add it; otherwise release the held variable whose multiplier
    has the wrong sign (the most negative), or stop at the KKT point (the
    exact optimum of the strictly convex QP).  With the shifted plan of the
    previous step as warm start the working set is almost right, and it takes
    a few linear solves; past ``max_iter`` the caller asks a QP backend.
    """
    from scipy.linalg import cho_factor, cho_solve

    x = np.clip(x0, lb, ub)
    at_up = x >= ub
    held = at_up | (x <= lb)
    scale = 1.0 + np.abs(q).max()
    for _ in range(max_iter):
        free = ~held
        target = x.copy()
        if free.any():
            rhs = -(q[free] + P[np.ix_(free, held)] @ x[held])
            try:
                target[free] = cho_solve(cho_factor(P[np.ix_(free, free)], check_finite=False), rhs, check_finite=False)
            except np.linalg.LinAlgError:
                return None
        p = target - x
        move = free & (p != 0.0)
        if np.any(np.abs(p[move]) > 0):
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(p > 0, (ub - x) / p, (lb - x) / p)
            room = np.where(move, room, np.inf)
            j = int(np.argmin(room))
            if room[j] < 1.0:
                x = x + max(room[j], 0.0) * p
                x[j] = ub[j] if p[j] > 0 else lb[j]
                held[j] = True
                at_up[j] = p[j] > 0
                continue
            x = target
        g = P @ x + q
        lam = np.where(held, np.where(at_up, -g, g), np.inf)  # >= 0 at the optimum
        j = int(np.argmin(lam))
        if lam[j] >= -1e-12 * scale:
            return x if np.all(np.isfinite(x)) else None
        held[j] = False
    return None
