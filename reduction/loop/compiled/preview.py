"""The preview compiled (numba): the unconstrained CTC along the reference, ``u_ref`` and ``B_ref`` per step.

The kernel of :func:`reduction.loop.preview.nominal_preview` (the reference):
from a state on the reference, each step's Newton solve of the CTC step
(:func:`dynamics.compiled.ctc.newton`) warm-started from the step before, its
task linearization ``B = d r_s / d u`` (:func:`dynamics.compiled.ctc.sensitivity`),
and the next state the step's own prediction ``q_i = q_{i-1} + h y_i``, ``y_i``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dynamics.compiled import CONVERGED, newton, sensitivity


@njit(cache=True)
def preview_loop(q, y, model, servo_tab, gains, l, w, u_ref, B_ref):
    """Fill ``u_ref`` (K, l) and ``B_ref`` (K, l, l) from the state ``(q, y)`` (n,) each, both updated in place.

    ``servo_tab``: :data:`~reduction.loop.compiled.records.ServoK` (row k at
    ``t_{k+1}``); ``gains``: :data:`~reduction.loop.compiled.records.GainsK`;
    ``w``: :func:`dynamics.compiled.newton_work`.  Rows from a step whose
    Newton solve fails repeat the row before (zeros at the first step).

    Returns
    -------
    int
        The steps filled by solves (K when all converged); -1-k where the
        linearization of step k was singular.
    """
    g, n_steps, n = gains, u_ref.shape[0], q.size
    m = w[6].shape[0]
    fy, flam, fu = y.copy(), np.zeros(m), np.zeros(l)
    free, S = np.ones(l, dtype=np.bool_), np.zeros((l, l))
    B, X = np.empty((l, l)), np.empty((n + m, l))
    for k in range(n_steps):
        servo = (servo_tab.G, servo_tab.r[k], servo_tab.c_s[k], servo_tab.bias[k])
        status, _, _ = newton(q, y, fy, flam, fu, free, S, l, False, g.h, g.P, g.D, model, servo, g.tol, g.max_iter, w)
        if status != CONVERGED:
            for i in range(k, n_steps):
                u_ref[i] = u_ref[k - 1]
                B_ref[i] = B_ref[k - 1]
            return k
        if not sensitivity(q, y, fy, flam, fu, g.h, g.P, g.D, model, servo, w, B, X):
            return -1 - k
        u_ref[k] = fu
        B_ref[k] = B
        for i in range(n):
            q[i] += g.h * fy[i]
            y[i] = fy[i]
    return n_steps
