"""Velocity estimators: what the controller takes for ``(q, y)`` from measured coordinates.

The contract (:class:`Estimator`) is small: :meth:`~Estimator.reset` once
before a run with an :class:`EstimatorRun` (step, initial state, model),
:meth:`~Estimator.update` once per step with the measured coordinates,
returning the estimate ``(q_hat, y_hat)``; :meth:`~Estimator.command`
receives the controller's commanded acceleration of the step just decided
(a model-based estimator may use it).  Built-ins, by name in
:data:`ESTIMATORS`:

* ``backward_difference``: ``y = (q_i - q_{i-1}) / h`` (the seed's);
* ``lowpass``: that difference through a digital Butterworth low-pass of
  order 1 or 2 at ``cutoff`` Hz (``scipy.signal.butter``, second-order
  sections), started in its steady state at the initial velocity;
* ``kalman``: a steady-state Kalman filter per coordinate on the double
  integrator ``p'' = a`` driven by the commanded acceleration, process
  noise ``accel_noise`` (m/s^2, white, held over the step) and measurement
  noise ``position_noise`` (m); gain from the discrete algebraic Riccati
  equation (``scipy.linalg.solve_discrete_are``); the estimate is projected
  onto the constraints (``phi = 0``, ``Phi_q y = 0``).  ``positions``:
  hand the controller the ``measured`` coordinates (default) or the
  ``filtered`` ones; ``velocity``: the ``step`` velocity
  ``(p_i - p_{i-1}) / h`` of the filtered positions (default: what eq. 4 of
  the backward-Euler step means by ``y_i``, a chord, not tangent to the
  constraints; on the seed's case A the exact velocity tracks 10x worse,
  1.79 against 0.19 mm, and so does the chord projected onto the tangent
  space, 1.73 mm) or the filter's ``instant`` one (projected).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .entry_points import load_entry_points
from .errors import ParameterError


@dataclass(frozen=True)
class EstimatorRun:
    """What an estimator knows of a run before it starts.

    Attributes
    ----------
    h : float
        Controller step (s).
    q0, y0 : ndarray (n,)
        The known initial state (m, m/s).
    model : ConstrainedModel or None
        The controller's model (None: coordinates without constraints).
    """

    h: float
    q0: np.ndarray
    y0: np.ndarray
    model: object


class Estimator:
    """Base class of velocity estimators; subclasses set ``name``, ``parameters`` and :meth:`update`."""

    name = "estimator"
    #: Parameter defaults; keyword arguments of the constructor override them.
    parameters: dict = {}

    def __init__(self, **params):
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise ParameterError(
                "estimator_params", f"{self.name}: unknown {sorted(unknown)}; expected {sorted(self.parameters)}"
            )
        self.params = {**self.parameters, **params}
        self.check()

    def check(self, h=None):
        """Raise :class:`ParameterError` for a parameter out of range (with the step ``h``, s, once known)."""

    def reset(self, run: EstimatorRun):
        """Start a run: forget everything of the last one."""
        self.run = run
        self.q_last = np.array(run.q0, dtype=float)

    def update(self, q_meas):
        """The estimate ``(q_hat, y_hat)`` (n,) each from the coordinates measured at this step."""
        raise NotImplementedError

    def command(self, acceleration):
        """The controller's commanded acceleration (n,) (m/s^2) for the step it just decided."""

    def kernel(self):
        """The name of the compiled kernel that computes exactly this estimator, or None.

        The compiled closed loop runs an estimator only through the kernel it
        names here (:mod:`dynamics.compiled.sensing`: ``"backward_difference"``,
        ``"lowpass"``, ``"kalman"``, with the gains :meth:`reset` computed);
        None (the default, and what a built-in answers for a subclass, which
        may override :meth:`update`) runs the Python loop under
        ``engine = "auto"`` and is refused under ``"compiled"``.

        Returns
        -------
        str or None
        """
        return None


def _number(name, value, what, ok):
    if not (isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value) and ok(value)):
        raise ParameterError(f"estimator_params.{name}", f"expected {what}, got {value!r}")


class BackwardDifference(Estimator):
    """``y_i = (q_i - q_{i-1}) / h``; the known initial velocity at the first step."""

    name = "backward_difference"

    def kernel(self):
        return self.name if type(self) is BackwardDifference else None

    def reset(self, run):
        super().reset(run)
        self.first = True

    def update(self, q_meas):
        q_meas = np.array(q_meas, dtype=float)
        y = np.array(self.run.y0, dtype=float) if self.first else (q_meas - self.q_last) / self.run.h
        self.first, self.q_last = False, q_meas
        return q_meas, y


class LowPass(BackwardDifference):
    """The backward difference through a Butterworth low-pass of ``order`` (1, 2) at ``cutoff`` (Hz)."""

    name = "lowpass"
    parameters = {"cutoff": 20.0, "order": 2}

    def kernel(self):
        return self.name if type(self) is LowPass else None

    def check(self, h=None):
        p = self.params
        _number("cutoff", p["cutoff"], "a positive frequency (Hz)", lambda v: v > 0)
        if p["order"] not in (1, 2) or isinstance(p["order"], bool):
            raise ParameterError("estimator_params.order", f"expected 1 or 2, got {p['order']!r}")
        if h is not None and not p["cutoff"] < 0.5 / h:
            raise ParameterError(
                "estimator_params.cutoff", f"expected below the Nyquist frequency {0.5 / h:g} Hz, got {p['cutoff']!r}"
            )

    def reset(self, run):
        from scipy.signal import butter, sosfilt_zi

        super().reset(run)
        self.check(run.h)
        self.sos = butter(self.params["order"], self.params["cutoff"], fs=1.0 / run.h, output="sos")
        y0 = np.asarray(run.y0, dtype=float)
        self.zi = sosfilt_zi(self.sos)[:, :, None] * y0[None, None, :]  # steady state at y0

    def update(self, q_meas):
        from scipy.signal import sosfilt

        q_meas, v = super().update(q_meas)
        y, self.zi = sosfilt(self.sos, v[None, :], axis=0, zi=self.zi)
        return q_meas, y[0]


def kalman_gain(h, accel_noise, position_noise):
    """Steady-state gain (2,) of the double integrator's Kalman filter, and its prior covariance (2, 2).

    ``x = (p, v)``, ``x_{k+1} = A x_k + B a_k + B w_k`` with ``w ~ N(0, accel_noise^2)``,
    ``z_k = p_k + v_k`` with ``v ~ N(0, position_noise^2)``.  Remembered by
    its arguments (scipy's Riccati solver takes ~30 ms; a study's runs share
    a few parameter sets); each call returns new arrays.
    """
    K, P = _kalman_gain(float(h), float(accel_noise), float(position_noise))
    return K.copy(), P.copy()


@functools.lru_cache(maxsize=64)
def _kalman_gain(h, accel_noise, position_noise):
    from scipy.linalg import solve_discrete_are

    A = np.array([[1.0, h], [0.0, 1.0]])
    B = np.array([[0.5 * h * h], [h]])
    C = np.array([[1.0, 0.0]])
    Q = B @ B.T * accel_noise**2
    R = np.array([[position_noise**2]])
    P = solve_discrete_are(A.T, C.T, Q, R)
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return K[:, 0], P


class Kalman(Estimator):
    """Steady-state Kalman filter per coordinate (module text), projected onto the constraints."""

    name = "kalman"
    parameters = {"accel_noise": 1.0, "position_noise": 1e-5, "positions": "measured", "velocity": "step"}

    def kernel(self):
        return self.name if type(self) is Kalman else None

    def check(self, h=None):
        for key in ("accel_noise", "position_noise"):
            _number(key, self.params[key], "a positive number", lambda v: v > 0)
        for key, allowed in (("positions", ("measured", "filtered")), ("velocity", ("step", "instant"))):
            if self.params[key] not in allowed:
                raise ParameterError(f"estimator_params.{key}", f"expected one of {allowed}, got {self.params[key]!r}")

    def reset(self, run):
        super().reset(run)
        h = run.h
        self.K, _ = kalman_gain(h, self.params["accel_noise"], self.params["position_noise"])
        self.p = np.array(run.q0, dtype=float)
        self.v = np.array(run.y0, dtype=float)
        self.a = np.zeros_like(self.p)
        self.first = True

    def command(self, acceleration):
        self.a = np.asarray(acceleration, dtype=float)

    def update(self, q_meas):
        from .plant import project

        q_meas = np.asarray(q_meas, dtype=float)
        if self.first:  # the known initial state, corrected by the first reading
            p_prior, v_prior = self.p, self.v
        else:
            h = self.run.h
            p_prior, v_prior = self.p + h * self.v + 0.5 * h * h * self.a, self.v + h * self.a
        innovation = q_meas - p_prior
        p, v = p_prior + self.K[0] * innovation, v_prior + self.K[1] * innovation
        self.p, self.v = (p, v) if self.run.model is None else project(self.run.model, p, v)
        q_out = q_meas if self.params["positions"] == "measured" else self.p
        v_out = self.v
        if self.params["velocity"] == "step":  # eq. 4's y_i = (q_i - q_{i-1}) / h: a chord, left as it is
            v_out = self.v if self.first else (self.p - self.p_last) / self.run.h
        elif self.run.model is not None:
            v_out = project(self.run.model, q_out, v_out)[1]
        self.first, self.p_last = False, self.p.copy()
        return np.array(q_out, dtype=float), np.array(v_out, dtype=float)


#: The built-in estimators by name.
ESTIMATORS = {cls.name: cls for cls in (BackwardDifference, LowPass, Kalman)}
#: Entry-point group of installed estimator plugins (as ``servoreduce.strategies`` for strategies).
ENTRY_POINT_GROUP = "servoreduce.estimators"

_registry = {name: (cls, "built-in") for name, cls in ESTIMATORS.items()}
_unavailable: dict[str, str] = {}
_entry_points_done = False


def register_estimator(cls, origin, override=()):
    """Register an :class:`Estimator` subclass under ``cls.name`` (a loose plugin file, an entry point).

    Returns
    -------
    str or None
        Why it was refused (a name of a built-in not in ``override``, no
        ``name`` of its own, ``parameters`` not a dict), or None.
    """
    if not isinstance(cls.parameters, dict):
        return f"{cls.__name__}.parameters must be a dict (name -> default), got {type(cls.parameters).__name__}"
    if cls.name == Estimator.name:
        return f"{cls.__name__} sets no name of its own"
    if cls.name in ESTIMATORS and cls.name not in override:
        return (
            f"defines estimator {cls.name!r}, the name of a built-in; rename it, or list it in the spec's "
            f"override_builtins = [{cls.name!r}] to replace the built-in"
        )
    _registry[cls.name] = (cls, origin)
    return None


def _discover_entry_points():
    global _entry_points_done
    if not _entry_points_done:
        _entry_points_done = True
        load_entry_points(ENTRY_POINT_GROUP, Estimator, register_estimator, _unavailable)


def get_estimator(name):
    """The estimator class registered as ``name`` (built-in, entry point or loaded plugin file)."""
    if name not in _registry:
        _discover_entry_points()
    if name not in _registry:
        why = f" ({_unavailable[name]})" if name in _unavailable else ""
        raise ParameterError("estimator", f"expected one of {sorted(_registry)}, got {name!r}{why}")
    return _registry[name][0]


def registered_estimators():
    """``{name: (class, origin)}`` of every available estimator."""
    _discover_entry_points()
    return dict(_registry)


def make_estimator(name, **params):
    """An estimator by name with ``params`` (checked)."""
    return get_estimator(name)(**params)
