"""Compare strategies step by step on the same saturated steps of a run."""

from __future__ import annotations

import numpy as np

from dynamics import CTCStep

from .controller import Controller, outside_bounds
from .simulate import simulate


def servo_costs_on_reference(strategies, reference, setup, rows=None):
    """Weighted servo error of each strategy on every saturated step of a reference run.

    The reference run (``simulate(setup, reference)``) gives the
    measured states; at each of its steps whose unconstrained torque leaves
    the bounds, every strategy decides from the same measured state, and its
    weighted servo error ``sum_j w_j R7_j^2`` ((m/s^2)^2) is recorded.

    Parameters
    ----------
    strategies : dict of str -> ReductionStrategy
    reference : ReductionStrategy
        Strategy of the reference run.
    setup : RunSetup
        The run (its measurement noise-free: the strategies' controllers
        read the reference's states as its controller did).
    rows : sequence of int or None
        Servo rows entering the cost (``sum_{j in rows} w_j R7_j^2``); all
        by default.

    Returns
    -------
    t : ndarray, shape (K,)
        Times ``t_i`` (s) of the saturated steps.
    costs : dict of str -> ndarray, shape (K,)
        NaN where a strategy's step failed.
    """
    ref = simulate(setup, reference)
    h, model, lower, upper = setup.h, setup.model, setup.lower, setup.upper
    ctc = CTCStep(model, setup.servo, setup.P, setup.D, h, friction=setup.controller_friction)
    meas = setup.new_measurement()
    controllers = {
        name: Controller(ctc, lower, upper, s, setup.weights, setup.priority) for name, s in strategies.items()
    }
    times, costs = [], {name: [] for name in strategies}
    for k in range(ref.t.size - 1):
        q0, y0 = meas.read(ref.q[k], ref.y[k], h, first=k == 0)  # what the reference's controller read
        t = ref.t[k + 1]
        full = ctc.solve(q0, y0, t)
        if not full.converged or not outside_bounds(full.u, lower, upper):
            continue
        times.append(t)
        for name, c in controllers.items():
            c.guess = (full.y, full.lam, full.u)
            c.u_prev = ref.u[k - 1] if k else np.zeros(model.l)
            out = c(q0, y0, t)
            if out.ok and rows is not None:
                costs[name].append(_row_cost(ctc, c, q0, y0, t, full, out.u, rows))
            else:
                costs[name].append(out.servo_cost if out.ok else np.nan)
    return np.array(times), {name: np.array(v) for name, v in costs.items()}


def _row_cost(ctc, controller, q0, y0, t, full, u, rows):
    """``sum_{j in rows} w_j R7_j^2`` of the step with torque ``u`` (eqs. 4-6 solved for it)."""
    l = u.size
    step = ctc.solve(q0, y0, t, (full.y, full.lam, full.u), np.ones(l, bool), u, np.zeros((0, l)))
    if not step.converged:
        return np.nan
    r = ctc.servo_residual(q0, y0, t, step)[list(rows)]
    return float(np.sum(controller.weights[list(rows)] * r * r))
