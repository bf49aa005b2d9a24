"""``mpc``'s constraints over the horizon: the box of each block and the torque rate between blocks.

With a rate limit ``r`` (l,) (N m/s) the controller knows, the torques of
the blocks ``u_0 .. u_{K-1}`` (each (l,), N m) must satisfy

    lower_step <= u_0 <= upper_step         (the step's reachable box:
                                             magnitude box and u_prev +- r h)
    lower <= u_k <= upper,  k >= 1          (the magnitude box)
    |u_k - u_{k-1}| <= r Delta,  k >= 1     (block starts are Delta apart)

The last are general linear rows ``-r Delta <= C U <= r Delta`` of the
stacked ``U`` (K l,); inputs without a rate (``r = inf``) have no rows.
Without a rate every block has the step's box and there are no rows
(:class:`Horizon` with ``C = None``), today's box QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import BOUND_TOL

#: Widening (N m) of the rate rows in priority mode's second level (:func:`segment_rows`).
SEGMENT_SLACK = 1e-9


@dataclass(frozen=True, eq=False)
class Rows:
    """General rows ``lo <= C x <= hi``.

    Attributes
    ----------
    C : ndarray, shape (m, k)
    lo, hi : ndarray, shape (m,)
    """

    C: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def violation(self, x):
        """Largest excess of ``x`` (k,) over the rows (units of ``C x``), 0 without rows; ``inf`` if not finite."""
        if not np.all(np.isfinite(x)):
            return np.inf
        if not self.C.shape[0]:
            return 0.0
        Cx = self.C @ x
        return float(np.maximum(self.lo - Cx, Cx - self.hi).max())


@dataclass(frozen=True, eq=False)
class Horizon:
    """Constraints of the stacked block torques ``U`` (K l,).

    Attributes
    ----------
    lb, ub : ndarray, shape (K l,)
        Box of each block (N m).
    l : int
        Inputs per block.
    rows : Rows or None
        The rate rows ``-r_j Delta <= u_k,j - u_{k-1},j <= r_j Delta`` (N m), one
        per block k >= 1 and input j with a finite rate; None without a rate.
    """

    lb: np.ndarray
    ub: np.ndarray
    l: int
    rows: Rows | None = None


def horizon(K, l, step_lower, step_upper, magnitude=None, rate=None, delta=0.0):
    """The :class:`Horizon` of a step.

    Parameters
    ----------
    K, l : int
        Blocks and inputs.
    step_lower, step_upper : ndarray, shape (l,)
        The step's box (N m): reachable from ``u_prev`` where a rate is known.
    magnitude : tuple of two ndarray (l,), or None
        The magnitude box (N m) of blocks ``k >= 1``; None: the step's box.
    rate : ndarray, shape (l,), or None
        The rate limit (N m/s, ``inf`` where none); None: no rows.
    delta : float
        Block length (s).

    Returns
    -------
    Horizon
    """
    if rate is None:
        return Horizon(np.tile(step_lower, K), np.tile(step_upper, K), l)
    lo, up = magnitude if magnitude is not None else (step_lower, step_upper)
    lb, ub = np.tile(lo, (K, 1)), np.tile(up, (K, 1))
    lb[0], ub[0] = step_lower, step_upper
    C, limit = rate_rows(K, l, np.asarray(rate, dtype=float), delta)
    return Horizon(lb.reshape(-1), ub.reshape(-1), l, Rows(C, -limit, limit))


def rate_rows(K, l, rate, delta):
    """``(C (m, K l), limit (m,))`` of ``|u_k,j - u_{k-1},j| <= rate_j delta``, inputs with finite rate."""
    inputs = np.flatnonzero(np.isfinite(rate))
    m = (K - 1) * inputs.size
    C = np.zeros((m, K * l))
    row = np.arange(m)
    k = np.repeat(np.arange(1, K), inputs.size)
    j = np.tile(inputs, K - 1)
    C[row, k * l + j] = 1.0
    C[row, (k - 1) * l + j] = -1.0
    return C, np.tile(rate[inputs] * delta, K - 1)


def gate_keeps(U, hz, margin=0.0):
    """Whether the unconstrained plan ``U`` (K, l) keeps within the horizon's constraints.

    Blocks ``k >= 1`` and the rate rows are tested to ``BOUND_TOL + margin``
    (N m): a positive margin lets the prediction leave by that much, a
    negative one asks it to stay that far inside (the gate's hysteresis while
    active).  Block 0 (``u*``) is tested against the step's box to
    ``BOUND_TOL``, and to ``BOUND_TOL + margin`` for a negative margin: a
    ``u*`` outside the box always plans, one just inside keeps planning.
    """
    if not np.all(np.isfinite(U)):
        return False
    l = U.shape[1]
    lb, ub = hz.lb.reshape(-1, l), hz.ub.reshape(-1, l)
    tol0 = BOUND_TOL + min(margin, 0.0)
    if not (np.all(U[0] <= ub[0] + tol0) and np.all(U[0] >= lb[0] - tol0)):
        return False
    tol = BOUND_TOL + margin
    if not (np.all(U[1:] <= ub[1:] + tol) and np.all(U[1:] >= lb[1:] - tol)):
        return False
    return hz.rows is None or hz.rows.violation(U.reshape(-1)) <= tol


def segment_rows(hz, U0, N, slack=SEGMENT_SLACK):
    """The rate rows of ``U = U0 + N t`` as rows in ``t``: ``lo - C U0 <= C N t <= hi - C U0``; None without.

    ``slack`` (N m) widens them: level 1's plan, which lies on the segments,
    meets the rows only to its backend's tolerance.
    """
    if hz.rows is None:
        return None
    C, shift = hz.rows.C, hz.rows.C @ U0
    return Rows(C @ N, hz.rows.lo - shift - slack, hz.rows.hi - shift + slack)
