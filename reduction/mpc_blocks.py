"""The preview in ``mpc``'s blocks: the means of the reference torque and of the task's input matrix.

Shared by :class:`reduction.mpc.MPC` and the compiled engine's packing of it
(:mod:`reduction.loop.mpc_pack`), so both plan on the same block model.
"""

from __future__ import annotations

import numpy as np


def block_means(preview, m):
    """Means of ``preview.u_ref`` (n_p, l) and ``preview.B_ref`` (n_p, l, l) over the m steps from each step on.

    The last sample is repeated past the end (a cumulative sum's differences).

    Returns
    -------
    u_mean : ndarray, shape (n_p, l)
        N m.
    B_mean : ndarray, shape (n_p, l, l)
        (m/s^2)/(N m).
    """

    def mean(a):
        padded = np.concatenate([a, np.repeat(a[-1:], m, axis=0)])
        c = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(padded, axis=0)])
        return (c[m:] - c[:-m])[: a.shape[0]] / m

    return mean(preview.u_ref), mean(preview.B_ref)
