"""How a strategy names its compiled kernel: :class:`KernelCall` and the kernel codes.

A strategy whose algorithm the compiled closed loop
(:mod:`reduction.loop.compiled.strategies`) implements says so through
:meth:`~reduction.base.ReductionStrategy.kernel`, returning a
:class:`KernelCall`; the engine (:mod:`reduction.loop.choice`) asks, it
never inspects the strategy's type or reads its parameters.  The codes live
here, numba-free, so the strategies can name them; the kernels import them
from here.

==========  =================================================
code        kernel
==========  =================================================
IGNORE      no reduction: the actuator clips (``none``)
SEED        clamp, keep rows by priority (``seed``)
ROW_PRIO    ``row-drop`` with ``mode = "priority"``
ROW_BEST    ``row-drop`` with ``mode = "best"``
WLS_AS      ``wls`` with ``form = "active-set"``
WLS_RED     ``wls`` with ``form = "redistributed"``
QP          ``qp`` with ``backend = "active-set"``
MPC         ``mpc`` (the modes and parameters its kernel honours)
==========  =================================================
"""

from __future__ import annotations

from typing import NamedTuple

IGNORE, SEED, ROW_PRIO, ROW_BEST, WLS_AS, WLS_RED, QP, MPC = 0, 1, 2, 3, 4, 5, 6, 7
#: Kernel codes by the name a message uses.
CODE_NAMES = {
    IGNORE: "none",
    SEED: "seed",
    ROW_PRIO: "row-drop priority",
    ROW_BEST: "row-drop best",
    WLS_AS: "wls active-set",
    WLS_RED: "wls redistributed",
    QP: "qp active-set",
    MPC: "mpc",
}
#: ``mpc``'s QP backends by kernel code (the index): ``active-set`` compiled, the others called from the kernel.
MPC_BACKENDS = ("active-set", "clarabel", "osqp", "daqp")
#: The numbers of ``KernelCall.mpc``, in order (:class:`reduction.mpc.MPC`'s parameters; ``first_row_factor``
#: multiplies the weight of the first priority row, 1 in ``weighted`` mode; ``output_reduce`` 0 or 1).
MPC_FIELDS = (
    "horizon", "block", "q_v", "q_T", "r", "gate_margin", "gate_release", "warm_start", "first_row_factor",
    "output_reduce", "backend",
)  # fmt: skip


class KernelCall(NamedTuple):
    """Which kernel reduces a strategy's tasks, with its parameters.

    Attributes
    ----------
    code : int
        One of the codes of this module.
    order : tuple of int or None
        Servo rows, most important first, for ``ROW_PRIO`` (l,); None: the
        run's priority.
    rho : float
        The ``qp`` regularization ``rho`` ((m/s^2)^2 per (N m)^2).
    mpc : tuple of float
        ``MPC``'s numbers, :data:`MPC_FIELDS` in order (the backend as its
        index in :data:`MPC_BACKENDS`); empty for the other kernels.
    """

    code: int
    order: tuple | None = None
    rho: float = 0.0
    mpc: tuple = ()


def declared_by(strategy, cls):
    """Whether ``strategy`` is an instance of ``cls`` itself, not of a subclass.

    A built-in offers its kernel only then: a subclass (a plugin) may
    override ``reduce`` or anything it calls, and an inherited kernel would
    silently run the parent's algorithm instead.  A subclass that wants a
    kernel declares one by overriding :meth:`~reduction.base.ReductionStrategy.kernel`.
    """
    return type(strategy) is cls
