"""The tolerances and iteration limits shared by the physics, the strategies and their kernels.

One home, imported by the Python reference and by the compiled kernels alike
(numba reads module-level numbers as compile-time constants), and part of
the kernel cache digest (:data:`dynamics.compiled.MODULES`,
:data:`reduction.loop.engine.KERNEL_MODULES`) and of a run's kernel digest
(:func:`reduction.loop.choice.kernel_digest`): editing a number here
recompiles the kernels that read it and changes the ids of the runs that
used them.  Pure numbers, no imports.
"""

#: Newton tolerance on the CTC residual's infinity norm (N and m/s^2 rows).
TOL = 1e-9
#: The CTC step's constraint rows are ``phi(q) / h^2``, and ``phi`` (a sum of products of coordinates) is
#: computed to about ``eps (1 + |q|_inf^2)``: their Newton tolerance is
#: ``max(TOL, PHI_ROUNDOFF eps (1 + |q0|_inf^2) / h^2)`` (:func:`dynamics.ctc.constraint_tolerance`), so a small
#: step on a large system converges at round-off instead of stalling there (TOL itself at the seed's 2 ms).
PHI_ROUNDOFF = 8.0
#: Newton iteration limit per step.
MAX_ITER = 25
#: Gauss-Newton iterations of the plant's position projection.
PROJECTION_ITER = 3
#: Slack (N m) below which a torque counts as within its bound.
BOUND_TOL = 1e-9
#: Distance (N m) within which a QP solution counts as at its bound.
ACTIVE_TOL = 1e-7
#: Iteration limit of the ``wls`` active-set loop (each adds or releases one bound).
MAX_ACTIVE_SET_ITER = 100
#: Relative size of the most negative bound multiplier still taken as zero by the active-set methods.
KKT_TOL = 1e-12
#: Cost decrease below which ``row-drop`` ``mode = "best"`` keeps the earlier row set ((m/s^2)^2).
COST_TIE = 1e-15
#: Largest condition number of a row-drop block ``B_RF`` taken as regular.
MAX_COND_ROWS = 1e12
#: Newton on an encoder reconstruction (:func:`dynamics.joints.coordinates_from_angles`): residual tolerance
#: (m, m^2) and iteration limit.
RECONSTRUCTION_TOL = 1e-13
RECONSTRUCTION_ITER = 30
#: Largest difference (rad) between a reconstruction's angles and the measured ones.
ANGLE_TOL = 1e-7
