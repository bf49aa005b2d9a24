"""An ``initial_state.q`` given in a spec: on the constraints (to round-off) and not singular."""

from __future__ import annotations

from dynamics.errors import SpecError

#: Largest distance (m) of a given ``initial_state.q`` from the constraints: round-off is projected, more refused.
Q0_TOL = 1e-6


def check_initial_q(model, q):
    """A given ``initial_state.q`` on the constraints of ``model``, up to :data:`Q0_TOL`, and not singular there.

    The loop projects the start onto ``phi(q) = 0`` (:func:`dynamics.project`);
    a start that needs more than round-off (the bundled specs' 8-digit values
    are ~1e-9 m off) is a wrong start, and one where the constraint Jacobian
    loses rank cannot be projected.  The distance is the minimum-norm
    Gauss-Newton step onto the constraints (m), computed with numpy alone
    (``validate`` loads no SciPy).

    Raises
    ------
    SpecError
        On ``initial_state.q``, naming the value and the violation.
    """
    import numpy as np

    phi = np.atleast_1d(np.asarray(model.constraints(q), dtype=float))
    if phi.size == 0 or not np.isfinite(q).all():
        return
    J = np.atleast_2d(model.constraint_jacobian(q))
    if np.linalg.matrix_rank(J) < J.shape[0]:
        raise SpecError(
            f"initial_state.q: {list(map(float, q))} is a singular configuration of {model.name} (the constraint "
            "Jacobian loses rank there); give a consistent start, or initial_state.offset to have one assembled"
        )
    off = float(np.max(np.abs(J.T @ np.linalg.solve(J @ J.T, phi))))
    if not off <= Q0_TOL:
        raise SpecError(
            f"initial_state.q: {list(map(float, q))} violates the constraints of {model.name} by {off:.3g} (m), "
            f"more than {Q0_TOL:g} m; give a consistent start (8 digits suffice), or initial_state.offset to have "
            "one assembled"
        )
