"""The compiled physics (numba): the kernels the compiled closed loop and the offline optimum call.

One face for what lies below it; code outside :mod:`dynamics` imports from
here, never from the submodules:

* :mod:`.inplace`: the in-place kernels of the compiled closed loop on the
  nonzero entries of the model's tensors (:func:`model_data`): CTC residual
  and Jacobian, accelerations, projection, the RK4 plant step
  (:func:`plant_step`);
* :mod:`.ctc`: Newton–Raphson on the CTC step and the task
  linearization (:func:`newton`, :func:`sensitivity`);
* :mod:`.kernels`: the dense kernels the Python loop calls (CTC residual,
  accelerations, plant step: :func:`plant_step_dense`);
* :mod:`.sensing`: encoders (joint angles, quantization, the Newton
  reconstruction of the coordinates) and the built-in velocity estimators
  (:func:`read`, packed by :func:`sensing_data`);
* :mod:`.lu`: a small LU factorization with partial pivoting;
* :mod:`.cache`: numba's on-disk cache kept in step with the sources
  (:func:`forget_stale`).

The tolerances and iteration limits the kernels use (Newton's, the
projection's, the strategies' bounds) are :mod:`dynamics.tolerances`'s, one
home for the Python code and the kernels alike.

The generic model-interface code of :mod:`dynamics` stays the reference of
every kernel here (``tests/dynamics/test_kernels.py``, ``test_inplace.py``).
"""

from .. import joints, tolerances
from . import cache, ctc, inplace, kernels, lu, sensing
from .cache import dispatchers, forget_stale, index_path, source_digest
from .ctc import CONVERGED, newton, newton_message, newton_work, sensitivity
from .inplace import model_data, plant_step
from .kernels import _add_quadratic_jacobian as quadratic_jacobian_dense
from .kernels import _input_matrix as input_matrix_dense
from .kernels import _phi_q as phi_q_dense
from .kernels import plant_step as plant_step_dense
from .lu import lu_apply, lu_factor
from .sensing import SensingK, SensingWorkK, sensing_data

#: The modules of the compiled physics whose kernels call one another, and the tolerances they are handed
#: (their sources form one cache digest; the compiled loop's is :data:`reduction.loop.engine.KERNEL_MODULES`).
MODULES = (tolerances, joints, lu, inplace, ctc, kernels, sensing)

__all__ = [
    "CONVERGED",
    "MODULES",
    "SensingK",
    "SensingWorkK",
    "cache",
    "ctc",
    "dispatchers",
    "forget_stale",
    "index_path",
    "inplace",
    "input_matrix_dense",
    "kernels",
    "lu",
    "lu_apply",
    "lu_factor",
    "model_data",
    "newton",
    "newton_message",
    "newton_work",
    "phi_q_dense",
    "plant_step",
    "plant_step_dense",
    "quadratic_jacobian_dense",
    "sensing",
    "sensing_data",
    "sensitivity",
    "source_digest",
]
