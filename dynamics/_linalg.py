"""Small dense solves with low call overhead (LAPACK ``gesv`` directly).

SciPy loads at the first solve, not with this module: ``servoreduce
validate`` builds models and runs without solving anything here.
"""

import numpy as np

_gesv = None  # scipy.linalg.lapack.dgesv, bound at the first solve


def solve(A, b):
    """Solve ``A x = b`` for square ``A`` (k, k) and ``b`` (k,) or (k, r).

    Raises ``numpy.linalg.LinAlgError`` when ``A`` is exactly singular.
    About four times less overhead than ``numpy.linalg.solve`` at k ~ 10.
    """
    global _gesv
    if _gesv is None:
        from scipy.linalg.lapack import dgesv as _gesv
    _, _, x, info = _gesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (gesv info={info})")
    return x
