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
==========  =================================================
"""

from __future__ import annotations

from typing import NamedTuple

IGNORE, SEED, ROW_PRIO, ROW_BEST, WLS_AS, WLS_RED, QP = 0, 1, 2, 3, 4, 5, 6
#: Kernel codes by the name a message uses.
CODE_NAMES = {
    IGNORE: "none",
    SEED: "seed",
    ROW_PRIO: "row-drop priority",
    ROW_BEST: "row-drop best",
    WLS_AS: "wls active-set",
    WLS_RED: "wls redistributed",
    QP: "qp active-set",
}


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
    """

    code: int
    order: tuple | None = None
    rho: float = 0.0


def declared_by(strategy, cls):
    """Whether ``strategy`` is an instance of ``cls`` itself, not of a subclass.

    A built-in offers its kernel only then: a subclass (a plugin) may
    override ``reduce`` or anything it calls, and an inherited kernel would
    silently run the parent's algorithm instead.  A subclass that wants a
    kernel declares one by overriding :meth:`~reduction.base.ReductionStrategy.kernel`.
    """
    return type(strategy) is cls
