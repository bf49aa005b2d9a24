"""The compiled closed loop (numba): one call per run, beneath :mod:`reduction.loop.engine`.

* :mod:`.loop`: :func:`~.loop.run_loop`, measurement -> CTC step -> reduction rounds -> actuator -> plant;
* :mod:`.actuator`: the actuator's delay, rate limit and lag, and the step's (reachable) box;
* :mod:`.strategies`: the kernels of the built-in per-step strategies;
* :mod:`.lsq`: least squares and box-QP kernels they share.

The Python loop (:mod:`reduction.loop.simulate`, :class:`~reduction.loop.controller.Controller`)
is the reference these kernels are tested against.
"""
