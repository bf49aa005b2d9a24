"""The named records the compiled loop and its strategy kernels exchange (numba-free).

Namedtuples, field for field with the Python objects they stand for, so a
kernel reads ``task.held[j]`` or ``w.B``, never a slot by position (numba
compiles attribute access on a namedtuple to the same code as an index).
Shapes: n coordinates, m constraints, l inputs (= servo rows), K steps;
``m_p`` the plant model's constraints.

* :data:`TaskK`: :class:`reduction.base.ServoTask`'s per-step fields
  (``B`` (l, l), ``u_star``, ``u_trial``, ``lower``, ``upper``, ``weights``,
  ``u_prev``, ``held_values`` (l,); ``priority`` (l,) int; ``held`` (l,)
  bool; ``round`` int); :func:`pack_task` makes one from a ``ServoTask``;
* :data:`ReductionK`: :class:`reduction.base.Reduction` in work arrays
  (``held`` (l,) bool, ``values`` (l,), ``S`` (l, l) whose first ``l_c``
  rows are the reduction);
* :data:`CallK`: :class:`reduction.kernel_call.KernelCall` packed
  (``code``, ``order`` (l,) int, ``rho``); :func:`pack_call`;
* :data:`GainsK`, :data:`BoundsK`, :data:`ServoK`, :data:`MeasureK`,
  :data:`OutputK`, :data:`WorkK`: the closed loop's gains, torque box,
  servo table, measurement, trajectories and work arrays
  (:func:`reduction.loop.compiled.loop.run_loop`);
* :data:`MPCK`: ``mpc``'s parameters, its model along the preview (built
  once per run by :func:`reduction.loop.mpc_pack.mpc_record`), its plan and
  counts (:mod:`reduction.loop.compiled.mpc`);
* :data:`ActuatorK`: :class:`dynamics.actuator.ActuatorState`'s parameters
  and state, the step's box and the applied torques
  (:mod:`reduction.loop.compiled.actuator`); :func:`actuator_record`.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

TaskK = namedtuple("TaskK", "B u_star u_trial lower upper weights priority u_prev held held_values round")
ReductionK = namedtuple("ReductionK", "held values S")
CallK = namedtuple("CallK", "code order rho")
#: ``h`` (s), ``P`` (1/s^2), ``D`` (1/s), Newton ``tol`` and ``max_iter``, plant ``substeps``, ``projection_iter``.
GainsK = namedtuple("GainsK", "h P D tol max_iter substeps projection_iter")
#: ``lower``, ``upper`` (l,) N m, ``weights`` (l,), ``priority`` (l,) int.
BoundsK = namedtuple("BoundsK", "lower upper weights priority")
#: ``G`` (l, n); per step k (at ``t_{k+1}``): ``r`` (K, l) m, ``c_s = -r'`` (K, l) m/s, ``bias = -r''`` (K, l) m/s^2.
ServoK = namedtuple("ServoK", "G r c_s bias")
#: The measurement: ``sensing`` (:data:`dynamics.compiled.SensingK`), its ``work``
#: (:data:`dynamics.compiled.SensingWorkK`) and its ``model`` data (:func:`dynamics.compiled.sensing_data`).
MeasureK = namedtuple("MeasureK", "sensing work model")
#: ``q``, ``y`` (K+1, n); ``u_cmd`` (K+1, l) N m; ``held`` (K+1, l) bool;
#: ``iterations``, ``rounds`` (K+1,) int; ``cost`` (K+1,) (m/s^2)^2.
OutputK = namedtuple("OutputK", "q y u_cmd held iterations rounds cost")
#: Work of :func:`dynamics.compiled.inplace.accelerations`: ``Phi`` (m_p, n), ``H`` (n, l), ``W`` (n, m_p),
#: ``S`` (m_p, m_p), ``f`` (n,), ``rhs`` (m_p,), ``piv`` (m_p,) int.
PlantWorkK = namedtuple("PlantWorkK", "Phi H W S f rhs piv")
#: The loop's work arrays (:func:`loop_work`).
WorkK = namedtuple("WorkK", "newton rk plant qm ym fy flam fu ry rlam ru B X u_prev u_clip reduction previous")
#: ``mpc`` (:mod:`reduction.loop.compiled.mpc`).  Parameters: ``m`` steps per block, ``K`` blocks, ``delta =
#: m h`` (s), ``q_v`` (s^2), ``q_T``, ``r``, ``gate_margin``, ``gate_release`` (N m), ``warm_start``,
#: ``output_reduce`` (bool), ``backend`` (index in :data:`reduction.kernel_call.MPC_BACKENDS`), ``factor`` (l,)
#: the weight factor of each servo row.  The model along the preview (n_p its steps): ``A_mean`` (n_p, l, l)
#: ``B_ref`` block means over kappa ((m/s^2)/(N m)), ``u_mean`` (n_p, l) and ``u_ref`` (n_p, l) N m; ``M``
#: (K, K), ``Zx`` (K, 2) the error weights, ``Phi`` (K, 2, 2) the gate's closed-loop propagation; ``r0``,
#: ``c0`` (T, l) the reference ``r(t_k)`` (m) and ``c = -r'(t_k)`` (m/s).  State: ``plan`` (K l,) N m,
#: ``plan_step`` (1,) int (-1: none), ``info`` (3, 7) sums, maxima and numbers of records of :data:`MPC_INFO`;
#: work ``Pw``,
#: ``Lw`` (K l, K l).
MPCK = namedtuple(
    "MPCK",
    "m K delta q_v q_T r gate_margin gate_release warm_start output_reduce backend factor "
    "A_mean u_mean u_ref M Zx Phi r0 c0 plan plan_step info Pw Lw",
)
#: The numbers ``mpc`` reports in ``Reduction.info`` on a step that plans (all but ``qp_time_us``), in
#: :data:`MPCK` ``info``'s order (``cond_SB`` only where ``output = "reduce"`` keeps rows).
MPC_INFO = ("active", "qp_solves", "backend_calls", "cold_starts", "qp_inexact", "rate_solves", "cond_SB")

#: Magnitude box ``lower``, ``upper`` (l,) N m; ``step_rate = rate h`` (l,) N m (``inf``: none); ``known``
#: (the controller plans in the reachable box); lag ``decay``, ``mean`` (l,) (0: none); ``line`` (max(d, 1), l)
#: the delay line (a ring, slot ``k % d``), ``d`` its length; ``v``, ``x`` (l,) the limiter's output and the lag's
#: state (N m); ``box_lower``, ``box_upper`` (l,) this step's box; ``applied`` (K+1, l) the torques held (N m).
ActuatorK = namedtuple(
    "ActuatorK", "lower upper step_rate known decay mean line d v x box_lower box_upper applied"
)  # fmt: skip


def pack_task(task):
    """A :class:`~reduction.base.ServoTask` as a :data:`TaskK` of contiguous arrays.

    Parameters
    ----------
    task : ServoTask

    Returns
    -------
    TaskK
    """
    f = np.ascontiguousarray
    return TaskK(
        f(task.B, dtype=float),
        f(task.u_star, dtype=float),
        f(task.u_trial, dtype=float),
        f(task.lower, dtype=float),
        f(task.upper, dtype=float),
        f(task.weights, dtype=float),
        np.asarray(task.priority, dtype=np.int64),
        f(task.u_prev, dtype=float),
        f(task.held, dtype=np.bool_),
        f(task.held_values, dtype=float),
        int(task.round),
    )


def pack_call(call, priority):
    """A :class:`~reduction.kernel_call.KernelCall` as a :data:`CallK`; ``order`` None takes ``priority`` (l,)."""
    order = priority if call.order is None else call.order
    return CallK(int(call.code), np.asarray(order, dtype=np.int64), float(call.rho))


def reduction_work(l):
    """A zeroed :data:`ReductionK` for l inputs."""
    return ReductionK(np.zeros(l, dtype=np.bool_), np.zeros(l), np.zeros((l, l)))


def loop_work(newton, n, m, l, m_plant):
    """The :data:`WorkK` of one run (allocated once); ``newton``: :func:`dynamics.compiled.newton_work`."""
    plant = PlantWorkK(
        np.empty((m_plant, n)),
        np.empty((n, l)),
        np.empty((n, m_plant)),
        np.empty((m_plant, m_plant)),
        np.empty(n),
        np.empty(m_plant),
        np.empty(m_plant, dtype=np.int64),
    )
    qm, ym, fy, flam, fu, ry, rlam, ru = (np.empty(k) for k in (n, n, n, m, l, n, m, l))
    return WorkK(
        newton, np.empty((9, n)), plant, qm, ym, fy, flam, fu, ry, rlam, ru,
        np.empty((l, l)), np.empty((n + m, l)), np.zeros(l), np.empty(l), reduction_work(l), reduction_work(l),
    )  # fmt: skip


def actuator_record(state, known, T):
    """The :data:`ActuatorK` of a run of T samples from an :class:`~dynamics.actuator.ActuatorState`.

    Parameters
    ----------
    state : ActuatorState
        Its ``step_rate``, ``decay`` and ``mean`` (l,) are handed in as they are.
    known : bool
        The controller knows the rate limit (:attr:`reduction.RunSetup.known_rates` is not None).
    T : int
        Samples of the run (``applied`` is (T, l), NaN until written).
    """
    l, f = state.lower.size, np.ascontiguousarray
    return ActuatorK(
        f(state.lower, dtype=float), f(state.upper, dtype=float), f(state.step_rate, dtype=float), bool(known),
        f(state.decay, dtype=float), f(state.mean, dtype=float), np.zeros((max(state.d, 1), l)), int(state.d),
        np.zeros(l), np.zeros(l), np.empty(l), np.empty(l), np.full((T, l), np.nan),
    )  # fmt: skip
