"""``mpc``'s record for the compiled loop: its model along the preview, built once per run.

:func:`mpc_record` turns an ``MPC`` :class:`~reduction.kernel_call.KernelCall`
and the run's preview into the :data:`~reduction.loop.compiled.records.MPCK`
the kernel (:mod:`reduction.loop.compiled.mpc`) reads: the block means of
``u_ref`` and ``B_ref / kappa`` over the whole preview (the blocks ``k >= 1``
of every step's model), the error weights and the gate's closed-loop
propagation of the horizon, the reference at each step's start, and the
plan's state.  The same functions build them as :class:`reduction.mpc.MPC`
uses, so both engines plan on the same numbers.  :func:`placeholder_record`
is the record of a run whose strategy is not ``mpc``.
"""

from __future__ import annotations

import numpy as np

from ..kernel_call import MPC, MPC_FIELDS
from ..mpc_blocks import block_means
from ..mpc_model import _error_weights, closed_loop
from .compiled.records import MPC_INFO, MPCK


def horizon_blocks(block, horizon, h):
    """``(m, K)``: steps per block and blocks of the horizon, as :meth:`reduction.mpc.MPC.block_model`."""
    m = max(1, int(round(block / h)))
    return m, int(round(horizon / (m * h))) + 1


def mpc_record(call, setup, preview):
    """The :data:`~reduction.loop.compiled.records.MPCK` of one run.

    Parameters
    ----------
    call : KernelCall
        Code ``MPC``; ``call.mpc`` in the order of :data:`~reduction.kernel_call.MPC_FIELDS`.
    setup : RunSetup
        Its step h (s), gains, priority and reference.
    preview : Preview
        ``u_ref`` (n_p, l), ``B_ref`` (n_p, l, l).

    Returns
    -------
    MPCK
    """
    r, rd, _ = setup.servo.reference(np.arange(setup.n_steps) * setup.h)  # at each step's start t_k
    return model_record(call, setup.h, setup.P, setup.D, setup.priority, preview, (r, -rd))


def model_record(call, h, P, D, priority, preview, reference=None):
    """:func:`mpc_record` from its parts; ``reference = (r, c)`` (T, l) each at the steps' starts, or None (empty).

    ``h`` (s), ``P`` (1/s^2), ``D`` (1/s), ``priority`` (l,) the servo rows, most important first.
    """
    p = dict(zip(MPC_FIELDS, call.mpc))
    l = preview.u_ref.shape[1]
    m, K = horizon_blocks(p["block"], p["horizon"], h)
    delta, kappa = m * h, 1.0 + h * D + h * h * P
    u_mean, B_mean = block_means(preview, m)
    M, Zx = _error_weights(K, float(delta), p["q_v"], p["q_T"])
    factor = np.ones(l)
    factor[priority[0]] = p["first_row_factor"]
    r, c = reference if reference is not None else (np.zeros((0, l)), np.zeros((0, l)))
    f = np.array  # writable copies: the preview and the cached weights are read-only
    return MPCK(
        m, K, float(delta), p["q_v"], p["q_T"], p["r"], p["gate_margin"], p["gate_release"],
        bool(p["warm_start"]), bool(p["output_reduce"]), int(p["backend"]), factor,
        f(B_mean / kappa), f(u_mean), f(preview.u_ref, dtype=float), f(M), f(Zx),
        f(closed_loop(float(P), float(D), float(delta), K)), f(r, dtype=float), f(c, dtype=float),
        np.zeros(K * l), np.full(1, -1, dtype=np.int64), np.zeros((3, len(MPC_INFO))),
        np.zeros((K * l, K * l)), np.zeros((K * l, K * l)),
    )  # fmt: skip


def placeholder_record(l):
    """An :data:`~reduction.loop.compiled.records.MPCK` of empty arrays, for a run without ``mpc``."""
    z1, z2, z3 = np.zeros(0), np.zeros((0, l)), np.zeros((0, l, l))
    return MPCK(
        1, 1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, False, 0, np.ones(l), z3, z2, z2, np.zeros((1, 1)),
        np.zeros((1, 2)), np.zeros((1, 2, 2)), z2, z2, z1, np.full(1, -1, dtype=np.int64),
        np.zeros((3, len(MPC_INFO))), np.zeros((0, 0)), np.zeros((0, 0)),
    )  # fmt: skip


def record_for(call, setup, preview):
    """:func:`mpc_record` for an ``MPC`` call, else :func:`placeholder_record`."""
    if call.code == MPC:
        return mpc_record(call, setup, preview)
    return placeholder_record(setup.model.l)


def strategy_info(mp):
    """``{key: {"sum", "max"}}`` of the counts of a run's planning steps, as the Python controller records them."""
    return {
        key: {"sum": float(mp.info[0, i]), "max": float(mp.info[1, i])}
        for i, key in enumerate(MPC_INFO)
        if mp.info[2, i] > 0
    }
