"""The spatial systems in both layouts of ``q``: fixed points substituted (the default) or kept as coordinates.

:meth:`dynamics.spatial.SpatialSystem.build` substitutes the fixed points;
``keep_fixed=True`` keeps them as coordinates held by linear constraints.
The systems' factories call ``build()`` themselves, so :func:`build` builds
the second layout with that default switched for the one call.
"""

from functools import partialmethod

import numpy as np

from dynamics.spatial import SpatialSystem
from dynamics.systems import SYSTEMS

LAYOUTS = [False, True]  # keep_fixed


def build(name, keep_fixed=False, **params):
    """``SYSTEMS[name].build(**params)``, its fixed points kept as coordinates if ``keep_fixed``."""
    if not keep_fixed:
        return SYSTEMS[name].build(**params)
    original = SpatialSystem.build
    SpatialSystem.build = partialmethod(original, keep_fixed=True)
    try:
        return SYSTEMS[name].build(**params)
    finally:
        SpatialSystem.build = original


def in_layout(model, blocks):
    """``q`` (n,) of ``model`` from ``blocks``: (name or None, (3,)) in the order the system adds them.

    A block named by one of ``model.fixed_points`` is left out (it is no
    coordinate of that model); None names a unit vector.
    """
    return np.concatenate([v for name, v in blocks if name not in model.fixed_points])


def free_coordinates(full, reduced):
    """Indices (n_reduced,) into ``q`` of ``full`` (fixed points as coordinates) of the coordinates of ``reduced``."""
    fixed = {full.point_index[full.point_names.index(name)] + d for name in reduced.fixed_points for d in range(3)}
    return np.array([i for i in range(full.n) if i not in fixed])
