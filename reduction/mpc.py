"""``mpc``: linear time-varying MPC on the servo-error dynamics (PREDICTIVE.md, "mpc").

At every step the strategy predicts the servo error over ``N + 1`` blocks of
length ``Delta`` from the measured ``(e0, edot0)``, with the torque held per
block and the task linearization along the reference from the preview
(:mod:`reduction.mpc_model`), and chooses the torques of all blocks within the
box by a condensed QP.  Block 0 is applied for one step h; the next step
solves again.  Most steps never get there: the gate returns ``u*`` unchanged
when the unconstrained CTC is predicted to stay inside the box.
"""

from __future__ import annotations

import numpy as np

from dynamics.tolerances import ACTIVE_TOL

from .base import Reduction, ReductionStrategy, RunContext, ServoTask
from .errors import ParameterError
from .kernel_call import MPC as MPC_CODE
from .kernel_call import MPC_BACKENDS, MPC_FIELDS, KernelCall, declared_by
from .mpc_blocks import block_means
from .mpc_model import (
    BlockModel,
    box_qp,
    hyperplane_segments,
    residual_qp,
    restrict,
    unconstrained_torques,
)
from .mpc_rate import gate_keeps, horizon, segment_rows
from .mpc_solve import PlanSolver
from .qp import BACKEND_MODULES as _KNOWN_BACKENDS
from .qp.general import GENERAL_BACKENDS

#: Weight ratio of the priority row over the others when the levels cannot be separated exactly.
PRIORITY_RATIO = 1e3
#: Largest condition number of ``S B_free`` accepted for ``output = "reduce"``.
MAX_COND = 1e8


#: Rate rows' excess (N m) up to which the box QP's optimum counts as meeting them.
RATE_TOL = 1e-12

#: Most blocks a horizon may have (``horizon / block``): the default has 40; the QP has (K + 1) l variables.
MAX_BLOCKS = 1000


class MPC(ReductionStrategy):
    """LTV-MPC over a preview horizon; box QP in the block torques.

    Model (:mod:`reduction.mpc_model`; per servo row, blocks k = 0..N of
    length ``Delta``, torque held in each): ``edd = A_k (u_k - u_ref,k) + d0``.
    ``A_k = B_ref / kappa`` and ``u_ref,k`` are the block's means over the
    preview, ``A_0 = B / kappa`` and ``u_ref,0`` the current step's.  The
    scaling is ``B / kappa``, not PREDICTIVE.md's ``B / (h kappa)``: here R7
    is eq. 7 divided by h, so ``B = dR7/du`` is already in (m/s^2)/(N m); a
    torque change ``du`` held over one step moves the plant's servo
    acceleration by ``B du / kappa`` (to 0.1 %, ``test_mpc.py``).  The offset
    ``d0 = edd* - A_0 (u* - u_ref,0)``, held over the horizon, makes
    ``u_0 = u*`` reproduce the error acceleration of the current CTC step,
    ``edd* = -(D edot0 + P (e0 + h edot0)) / kappa``
    (:func:`commanded_error_acceleration`; ``task.alpha_des`` is the task
    acceleration, the reference's acceleration included, not the error's).

    Cost: ``sum_k X_k^T Q X_k + r sum_k ||u_k - u_ref,k||^2`` over the states
    ``X = (e, edot)`` after each block, ``Q = diag(W, q_v W)``, ``q_T Q`` on
    the last block; target X = 0 (the reference); the torque box on every
    block.  Block 0 lasts ``Delta`` in the prediction and is applied for one
    step h; the next step solves again, warm-started from this plan.

    The gate: the unconstrained CTC makes each error decay as
    ``edd = -(P e + D edot)`` from ``(e0, edot0)``; the torque it would need at
    each block start ``tau_k = k Delta`` is ``u_ref,k + A_k^{-1} (edd(tau_k) - d0)``
    (``u*`` itself for block 0).  If every one is inside the box, ``reduce``
    returns ``Reduction.keep_all``: ``u*`` is applied bit for bit.  Block 0
    is tested exactly (``BOUND_TOL``); blocks k >= 1 (and the rate rows)
    with ``gate_margin`` (N m) of room: a noise-aware threshold, since the
    later blocks extrapolate the measured ``edot0``.  While the previous step
    planned, the gate lets go only when every block, ``u*`` included, is
    ``gate_release`` inside the box (hysteresis: under encoder noise ``u*``
    crosses the bound back and forth as a saturation ends).  Both 0 (the defaults): the gate of before.

    A rate limit the controller knows (``task.rate_limit`` r (l,), N m/s):
    block 0 lies in the step's box (``task.lower/upper``, the magnitude box
    and ``u_prev +- r h``), blocks k >= 1 in the magnitude box (from
    :meth:`reset`'s ``RunContext``), and consecutive blocks obey
    ``|u_k - u_{k-1}| <= r Delta`` (:mod:`reduction.mpc_rate`); the gate
    tests the unconstrained plan against the same constraints.  The rows are
    general inequalities: the box QP's optimum is used where it meets them,
    else ``rate_backend`` solves the QP with them
    (:func:`reduction.qp.general.solve_general_qp`).  The shifted plan of the
    previous step meets them (block 0 moves ``h / Delta`` of the way to block
    1, at most ``r h``).  Without a rate the QP and the gate are the box-only
    ones, bit for bit.

    ``mode = "priority"``: lexicographic over the horizon (Del Prete et al.,
    ICRA 2014).  Level 1 minimises the predicted eq.-7 residuals of the first
    row of ``task.priority`` over the horizon (``residual_qp``: each block's
    acceleration minus the CTC law's from the block's initial state), with
    the torque weight r; level 2 minimises the weighted cost of the other
    rows with level 1's acceleration of that row fixed in every block (which
    fixes its residuals and errors).  For l = 2 that leaves each block's
    torque on a segment of a line, so level 2 is again a box QP, in the
    positions on the segments: exact, with box-only backends.  For l > 2, or
    with ``priority_ratio > 0``, one QP weights the first row
    ``priority_ratio`` (default ``PRIORITY_RATIO`` = 1e3) times the others.

    Output: ``"hold"`` holds every input at ``u_0`` (l_c = 0).  ``"reduce"``
    holds the inputs ``u_0`` has at a bound and keeps, for the free inputs F,
    ``S = B_F^T W (I - rr^T)``, ``r`` the unit planned residual
    ``B (u_0 - u*)``: ``S r = 0``, so the linearized reduced step gives back
    ``u_0`` and the nonlinear one keeps the residual along the planned one;
    ``info["cond_SB"] = cond(S B_F)``.  Without an input at a bound (a plan
    that slows down ahead of a saturation) or with ``cond(S B_F) > MAX_COND``
    every input is held.  A further round of a step (a free torque left the
    box in the nonlinear step) holds every input, at the bound it crossed.

    ``info``: ``active`` (1 when the QP ran), ``qp_solves``, ``cold_starts``
    (QPs the warm start left to a cold active set), ``qp_inexact`` (backend
    answers used although they missed the optimality check), ``backend_calls``
    (QPs the warm-started active set left to the backend), ``rate_solves``
    (QPs solved with the rate rows), ``qp_time_us``, ``cond_SB``.

    Parameters
    ----------
    horizon : float
        ``N Delta`` (s); there are ``N + 1`` blocks.
    block : float
        ``Delta`` (s), rounded to a multiple of h.
    q_v : float
        Weight of the error rate relative to the error (s^2).
    q_T : float
        Factor of the last block's state weight.
    r : float
        Torque weight (m^2 / (N m)^2).
    backend : {"clarabel", "osqp", "daqp", "active-set"}
        QP backend by name (``make_backend``), for the QPs the warm start
        and the cold start do not settle (``"active-set"``: the exact primal
        active set of :mod:`reduction.qp.active_set_backend`, compiled in the
        compiled loop; a library is called from the kernel there).
    mode : {"weighted", "priority"}
    output : {"hold", "reduce"}
    priority_ratio : float
        0: the exact two levels (l = 2); positive: the weight ratio instead.
    warm_start : bool
        Solve each QP first by the primal active-set method from the plan of
        the previous step shifted by one step (:func:`box_qp_active_set`,
        which stops only at the KKT point, the exact optimum); the backend
        where it does not converge.  ``False``: the backend always.
    gate_margin : float
        Room (N m, >= 0) the gate gives blocks k >= 1 of the unconstrained
        plan beyond the box and the rate rows before the QP runs.
    gate_release : float
        While the previous step planned, the gate returns to ``u*`` only when
        every block is this far (N m, >= 0) inside the box and the rows.
    rate_backend : {"clarabel", "osqp", "daqp"}
        Backend of the QPs with rate rows (DAQP, a dense dual active set, is
        about 15 times faster than Clarabel on the default horizon's 82-variable QPs).
    """

    name = "mpc"
    parameters = {
        "horizon": 1.6,
        "block": 0.04,
        "q_v": 0.01,
        "q_T": 10.0,
        "r": 1e-4,
        "backend": "clarabel",
        "mode": "weighted",
        "output": "hold",
        "warm_start": True,
        "priority_ratio": 0.0,
        "gate_margin": 0.0,
        "gate_release": 0.0,
        "rate_backend": "daqp",
    }
    choices = {
        "backend": tuple(b for b in ("clarabel", "osqp", "daqp", "active-set") if b in _KNOWN_BACKENDS),
        "mode": ("weighted", "priority"),
        "output": ("hold", "reduce"),
        "rate_backend": GENERAL_BACKENDS,
    }
    needs_preview = True
    every_step = True

    def __init__(self, **params):
        super().__init__(**params)
        p = self.params
        for key in ("horizon", "block"):
            if not (np.isfinite(p[key]) and p[key] > 0):
                raise ParameterError(key, f"expected a positive number of seconds, got {p[key]!r}")
        if p["block"] > p["horizon"]:
            raise ParameterError("block", f"expected at most the horizon ({p['horizon']!r} s), got {p['block']!r} s")
        if p["horizon"] / p["block"] > MAX_BLOCKS:
            raise ParameterError(
                "horizon",
                f"horizon / block = {p['horizon'] / p['block']:.3g} blocks, more than {MAX_BLOCKS}: the condensed QP "
                "would not fit a step; shorten the horizon or lengthen the block",
            )
        for key in ("q_v", "q_T", "r", "priority_ratio", "gate_margin", "gate_release"):
            if not (np.isfinite(p[key]) and p[key] >= 0):
                raise ParameterError(key, f"expected a finite number >= 0, got {p[key]!r}")
        self._solver = PlanSolver(p["backend"], p["rate_backend"], p["warm_start"])
        self._plan, self._means, self._magnitude = None, None, None

    def kernel(self, l):
        """:data:`~reduction.kernel_call.MPC` with the parameters, or None where the kernel does not honour them.

        The kernel (:mod:`reduction.loop.compiled.mpc`) solves the weighted box
        QP: ``mode = "weighted"``, and ``"priority"`` where it is the weight
        ratio (``priority_ratio > 0`` or l != 2); the exact two levels (l = 2,
        ``priority_ratio = 0``) run the Python loop.  A rate limit the
        controller knows is the engine's to check (:func:`reduction.loop.choice.compiled_reason`).
        """
        p = self.params
        if not declared_by(self, MPC) or p["backend"] not in MPC_BACKENDS:
            return None
        factor = 1.0
        if p["mode"] == "priority":
            if p["priority_ratio"] == 0 and l == 2:
                return None
            factor = float(p["priority_ratio"]) or PRIORITY_RATIO
        numbers = {
            **{key: float(p[key]) for key in ("horizon", "block", "q_v", "q_T", "r", "gate_margin", "gate_release")},
            "warm_start": float(bool(p["warm_start"])),
            "first_row_factor": factor,
            "output_reduce": float(p["output"] == "reduce"),
            "backend": float(MPC_BACKENDS.index(p["backend"])),
        }
        return KernelCall(MPC_CODE, mpc=tuple(numbers[key] for key in MPC_FIELDS))

    def reset(self, run: RunContext) -> None:
        self._plan, self._means = None, None
        self._solver.reset()
        self._magnitude = (np.array(run.lower, dtype=float), np.array(run.upper, dtype=float))

    # -- the step -------------------------------------------------------------

    def reduce(self, task: ServoTask) -> Reduction:
        l = task.l
        if task.round > 0:  # the nonlinear step pushed a free torque out: hold all
            values = np.where(task.held, task.held_values, np.clip(task.u_trial, task.lower, task.upper))
            return Reduction(np.ones(l, bool), values, np.zeros((0, l)), {"active": 0})
        model = self.block_model(task)
        hz = self.horizon(task, model)
        U_unc = unconstrained_torques(model, task.P, task.D, task.u_star)
        if gate_keeps(U_unc, hz, self._gate_margin(task)):
            self._plan = None
            return Reduction.keep_all(l)
        self._solver.start_step()
        start = np.clip(U_unc.reshape(-1), hz.lb, hz.ub).reshape(model.K, l)
        warm = {key: self._shifted(task, model, start, key) for key in ("U", "U1")}
        plan = {}
        if self.params["mode"] == "priority":
            U = self._priority(task, model, hz, warm, plan)
        else:
            P, q, _, _ = box_qp(model, task.weights, *self._weights(), task.lower, task.upper)
            U = self._solver.solve(P, q, hz.lb, hz.ub, warm["U"], hz.rows)
        plan["U"] = U = np.clip(U, hz.lb, hz.ub).reshape(model.K, l)
        self._plan = (task.step, plan)
        return self._output(task, U[0], {"active": 1, **self._solver.info()})

    def _shifted(self, task, model, start, key):
        """Warm start (K l,): the last plan's ``key`` moved on by the steps since, else ``start`` (K, l)."""
        if self._plan is None or key not in self._plan[1]:
            return start.reshape(-1)
        step, U = self._plan[0], self._plan[1][key].reshape(model.K, -1)
        pos = np.arange(model.K) + (task.step - step) * task.h / model.delta  # in old blocks
        i = np.minimum(pos.astype(int), U.shape[0] - 1)
        j = np.minimum(i + 1, U.shape[0] - 1)
        f = np.clip(pos - i, 0.0, 1.0)[:, None]
        return ((1 - f) * U[i] + f * U[j]).reshape(-1)

    def horizon(self, task: ServoTask, model: BlockModel):
        """The constraints of the plan (:func:`reduction.mpc_rate.horizon`).

        Without ``task.rate_limit`` every block has the step's box.  With it,
        block 0 the step's (reachable) box, later blocks the magnitude box
        remembered at :meth:`reset` (the step's box for a task built by hand,
        without a reset), and the rate rows between blocks.
        """
        if task.rate_limit is None:
            return horizon(model.K, task.l, task.lower, task.upper)
        return horizon(model.K, task.l, task.lower, task.upper, self._magnitude, task.rate_limit, model.delta)

    def _gate_margin(self, task):
        """``gate_margin`` (N m), or ``-gate_release`` while the previous step planned (the hysteresis)."""
        if self._plan is not None and task.step - self._plan[0] == 1:
            return -float(self.params["gate_release"])
        return float(self.params["gate_margin"])

    def block_model(self, task: ServoTask) -> BlockModel:
        """The :class:`BlockModel` of the step: blocks from the preview, block 0 from the task."""
        h = task.h if task.h > 0 else 1.0
        m = max(1, int(round(self.params["block"] / h)))
        K = int(round(self.params["horizon"] / (m * h))) + 1
        l, kappa = task.l, task.kappa
        zeros = np.zeros(l)
        e0 = zeros if task.e0 is None else task.e0
        edot0 = zeros if task.edot0 is None else task.edot0
        edd_star = commanded_error_acceleration(task, e0, edot0)
        A = np.empty((K, l, l))
        A[0] = task.B / kappa
        if task.preview is not None:
            u_mean, B_mean = self._block_means(task.preview, m)
            idx = np.minimum(task.step + m * np.arange(K), u_mean.shape[0] - 1)
            u_ref = u_mean[idx]
            u_ref[0] = task.preview.u_ref[min(task.step, task.preview.u_ref.shape[0] - 1)]
            A[1:] = B_mean[idx[1:]] / kappa
        else:  # no preview (a task built by hand): the current linearization held
            u_ref = np.tile(task.u_star, (K, 1))
            A[1:] = A[0]
        d0 = edd_star - A[0] @ (task.u_star - u_ref[0])
        return BlockModel(delta=m * h, A=A, u_ref=u_ref, d0=d0, e0=e0, edot0=edot0)

    def _block_means(self, preview, m):
        """Means of ``u_ref`` and ``B_ref`` over the m steps from each step on (:func:`block_means`), kept per run."""
        if self._means is None or self._means[0] is not preview or self._means[1] != m:
            self._means = (preview, m, *block_means(preview, m))
        return self._means[2], self._means[3]

    def _weights(self):
        p = self.params
        return float(p["q_v"]), float(p["q_T"]), float(p["r"])

    def _priority(self, task, model, hz, warm, plan):
        """Lexicographic: the first priority row over the horizon, then the others (within ``hz``)."""
        l, first = task.l, task.priority[0]
        lo, up = task.lower, task.upper
        w1 = np.zeros(l)
        w1[first] = 1.0
        ratio = float(self.params["priority_ratio"])
        if ratio > 0 or l != 2:  # box-only backends: the weight ratio
            w = np.where(w1 > 0, ratio or PRIORITY_RATIO, 1.0) * task.weights
            P, q, _, _ = box_qp(model, w, *self._weights(), lo, up)
            return self._solver.solve(P, q, hz.lb, hz.ub, warm["U"], hz.rows)
        P1, q1 = residual_qp(model, w1, task.P, task.D, task.h, float(self.params["r"]))
        U1 = plan["U1"] = self._solver.solve(P1, q1, hz.lb, hz.ub, warm["U1"], hz.rows)
        a = model.A[:, first, :]  # (K, 2)
        c = np.einsum("ka,ka->k", a, U1.reshape(model.K, l) - model.u_ref)
        U0, N, tlo, thi = hyperplane_segments(a, c, model.u_ref, hz.lb.reshape(-1, l), hz.ub.reshape(-1, l))
        P2, q2, _, _ = box_qp(model, 1.0 - w1, *self._weights(), lo, up)
        t0 = np.clip(N.T @ (warm["U"] - U0), tlo, thi)
        if self._plan is not None and "side" in self._plan[1]:  # the ends held at the last step, shifted
            side = self._shifted(task, model, None, "side")
            t0 = np.where(side > 0.5, thi, np.where(side < -0.5, tlo, t0))
        t = self._solver.solve(*restrict(P2, q2, U0, N), tlo, thi, t0, segment_rows(hz, U0, N))
        plan["side"] = np.where(t >= thi, 1.0, np.where(t <= tlo, -1.0, 0.0))[:, None]
        return U0 + N @ t

    def _output(self, task, u0, info):
        l = task.l
        hold_all = Reduction(np.ones(l, bool), u0, np.zeros((0, l)), info)
        if self.params["output"] == "hold":
            return hold_all
        at_upper = u0 >= task.upper - ACTIVE_TOL
        at_lower = u0 <= task.lower + ACTIVE_TOL
        held = at_upper | at_lower
        if not held.any() or held.all():
            return hold_all
        values = np.where(at_upper, task.upper, np.where(at_lower, task.lower, u0))
        r = task.B @ (u0 - task.u_star)
        norm = np.linalg.norm(r)
        proj = np.eye(l) - np.outer(r, r) / norm**2 if norm > 0 else np.eye(l)
        B_F = task.B[:, ~held]
        S = B_F.T * task.weights[None, :] @ proj
        cond = np.linalg.cond(S @ B_F)
        if not np.isfinite(cond) or cond > MAX_COND:
            return hold_all
        return Reduction(held, values, S, {**info, "cond_SB": float(cond)})


def commanded_error_acceleration(task, e0, edot0):
    """Servo error acceleration (l,) of the unconstrained CTC step, m/s^2.

    Eq. 7 at ``u*`` makes the error of the step obey
    ``edd + D edot_i + P e_i = 0`` with ``edot_i = edot0 + h edd`` and
    ``e_i = e0 + h edot_i`` (backward Euler), so
    ``edd* = -(D edot0 + P (e0 + h edot0)) / kappa``.  (``task.alpha_des`` is
    the commanded *task* acceleration ``G_q qdd``: it includes the
    reference's own acceleration, ``edd* = alpha_des + G_q' y + c'``.)
    """
    return -(task.D * edot0 + task.P * (e0 + task.h * edot0)) / task.kappa
