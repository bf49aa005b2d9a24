"""A test model with quadratic input columns: the two-link arm with a random symmetric ``W``.

``H(q)[i, j] = (E_j q)_i + q^T W_ji q`` (:mod:`dynamics.model`).  The spatial
systems that have such columns are built elsewhere; this one keeps the arm's
constraints, masses and task, so the engines and kernels meet ``W`` on a
system whose every other part is known.  ``scale`` keeps the quadratic part
a fraction of the linear one (``E`` ~ 1/L^2, ``q`` ~ L for the arm's links),
so ``G M^-1 H`` stays far from singular along the seed's path.
"""

from dataclasses import fields, replace

import numpy as np

from dynamics.model import ConstrainedModel, NaturalCoordinateModel


def with_quadratic_inputs(model, seed=0, scale=0.3, constant=0.0):
    """``model`` with ``W = scale * sym(N(0, 1))`` (l, n, n, n), symmetric in its last two axes, and,
    for ``constant`` > 0, a constant part ``e = constant * N(0, 1)`` (l, n) of the input columns."""
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(model.l, model.n, model.n, model.n))
    e = constant * rng.normal(size=(model.l, model.n)) if constant > 0 else None
    name = f"{model.name}+W" + ("+e" if e is not None else "")
    return replace(model, W=scale * 0.5 * (W + W.swapaxes(2, 3)), e=e, name=name)


class GenericModel(NaturalCoordinateModel):
    """A natural-coordinate model whose accelerations are the generic solve, not the compiled kernel."""

    accelerations = ConstrainedModel.accelerations


def generic(model):
    """The same model, its accelerations by :meth:`ConstrainedModel.accelerations` (the Python reference)."""
    return GenericModel(**{f.name: getattr(model, f.name) for f in fields(model)})


class UnfusedModel(GenericModel):
    """The same again, without ``kernel_data``: the CTC step and the plant take the generic, unfused code."""

    @property
    def kernel_data(self):
        raise AttributeError("kernel_data: this model runs the generic model-interface code only")


def unfused(model):
    """``model`` as :class:`UnfusedModel` (the Python reference of every fused kernel)."""
    return UnfusedModel(**{f.name: getattr(model, f.name) for f in fields(model)})
