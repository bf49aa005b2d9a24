"""A robot's measurement: joint encoders (or noisy coordinates) and a velocity estimator.

:class:`Sensors` reads the plant as a controller on hardware would.  With
encoders it reads the measured joints' angles (:mod:`dynamics.joints`: every
actuated joint and the passive ones the system declares), adds Gaussian
noise (``encoder_noise``, rad) and quantizes them to ``encoder_resolution``
(rad per joint; :func:`resolution_from_bits` gives ``2 pi / 2^bits``), and
reconstructs the natural coordinates from the angles by the model's
kinematics (:func:`~dynamics.joints.coordinates_from_angles`, Newton from the
last reconstruction).  Without encoders it reads the coordinates with
``noise`` (m) and ``quantization`` (m), as :class:`~dynamics.plant.Measurement`
does.  Either way the estimator (:mod:`dynamics.estimators`) makes
``(q_hat, y_hat)`` of them.  It runs in the Python loop.
"""

from __future__ import annotations

import traceback
from pathlib import Path

import numpy as np

from .errors import MeasurementError, ParameterError
from .estimators import EstimatorRun, make_estimator
from .joints import check_measurable, coordinates_from_angles, joint_angles


def resolution_from_bits(bits):
    """Encoder resolution (rad) of ``bits`` per revolution: ``2 pi / 2^bits`` (scalar or array)."""
    b = np.asarray(bits)
    if not (np.issubdtype(b.dtype, np.integer) and np.all((b >= 1) & (b <= 40))):
        raise ParameterError("encoder_bits", f"expected integers from 1 to 40, got {bits!r}")
    return 2 * np.pi / 2.0 ** b.astype(float)


class Sensors:
    """Encoders or coordinates, and an estimator (module text).

    Parameters
    ----------
    model : NaturalCoordinateModel
        The controller's model: its measured joints and kinematics.
    encoder_resolution : float, sequence (J,) or None
        Quantum (rad) of each measured joint's encoder (0: exact angles);
        None reads the coordinates instead.
    encoder_noise : float
        Standard deviation (rad) of the noise on each angle.
    noise, quantization : float
        On the coordinates (m), when there are no encoders.
    seed : int
        Seed of the noise generator.
    estimator : str or Estimator
        A built-in's name or an instance.
    estimator_params : dict or None
        Parameters of a built-in estimator.
    """

    kind = "sensors"

    def __init__(
        self,
        model,
        encoder_resolution=None,
        encoder_noise=0.0,
        noise=0.0,
        quantization=0.0,
        seed=0,
        estimator="backward_difference",
        estimator_params=None,
    ):
        self.model, self.seed = model, seed
        for name, value in (("encoder_noise", encoder_noise), ("noise", noise), ("quantization", quantization)):
            if not (np.isfinite(value) and value >= 0):
                raise ParameterError(name, f"expected a number >= 0, got {value!r}")
        self.encoder_noise, self.noise, self.quantization = float(encoder_noise), float(noise), float(quantization)
        self.joints = tuple(j for j in getattr(model, "joints", ()) if j.measured)
        self.resolution = None
        if encoder_resolution is not None:
            check_measurable(model, self.joints)
            res = np.asarray(encoder_resolution, dtype=float)
            if res.ndim > 1 or res.size not in (1, len(self.joints)):
                names = [j.name for j in self.joints]
                raise ParameterError(
                    "encoder_resolution", f"expected one number or {len(names)} (one per measured joint {names})"
                )
            res = np.broadcast_to(res, (len(self.joints),)).copy()
            if not np.all(np.isfinite(res) & (res >= 0)):
                raise ParameterError("encoder_resolution", f"expected numbers >= 0 (rad), got {encoder_resolution!r}")
            self.resolution = res
        if isinstance(estimator, str):
            estimator = make_estimator(estimator, **(estimator_params or {}))
        elif estimator_params:
            raise ParameterError("estimator_params", "given with an estimator instance; set its parameters on it")
        self.estimator = estimator
        self.reset()

    def check(self, h):
        """Checks that need the step ``h`` (s): the estimator's (a low-pass below Nyquist)."""
        self.estimator.check(h)

    def reset(self):
        """Start again: the noise generator at its seed, no past reading."""
        self.rng = np.random.default_rng(self.seed)
        self._q_last = None

    def positions(self, q):
        """The measured coordinates (n,) of the true ``q`` (encoders and reconstruction, or noisy coordinates)."""
        if self.resolution is None:
            qm = q + self.rng.normal(0.0, self.noise, q.shape) if self.noise else np.array(q, dtype=float)
            return np.round(qm / self.quantization) * self.quantization if self.quantization else qm
        theta = joint_angles(self.joints, q)
        if self.encoder_noise:
            theta = theta + self.rng.normal(0.0, self.encoder_noise, theta.shape)
        res = self.resolution
        theta = np.where(res > 0, np.round(theta / np.where(res > 0, res, 1.0)) * res, theta)
        guess = q if self._q_last is None else self._q_last  # the first reading starts Newton at the known q0
        return coordinates_from_angles(self.model, self.joints, theta, guess)

    def read(self, q, y, h, first):
        """The estimate ``(q_hat, y_hat)`` (n,) of the true state ``(q, y)``; ``y`` is used at the first step only.

        The estimator gets read-only copies; what it raises or returns amiss
        (not two finite (n,) arrays) is a :class:`~dynamics.errors.MeasurementError`
        naming it, which ends the run as ``measurement_failed``.
        """
        qm = self.positions(np.asarray(q, dtype=float))
        if first:
            run = EstimatorRun(h=float(h), q0=_frozen(qm), y0=_frozen(y), model=self.model)
            self._call("reset", run)
        self._q_last = qm
        out = self._call("update", _frozen(qm))
        n = qm.size
        try:
            q_hat, y_hat = (np.asarray(a, dtype=float) for a in out)
        except (TypeError, ValueError):
            why = f"estimator {self.estimator.name!r}: update returned {out!r:.80}, not (q, y)"
            raise MeasurementError(why) from None
        if (
            q_hat.shape != (n,)
            or y_hat.shape != (n,)
            or not (np.all(np.isfinite(q_hat)) and np.all(np.isfinite(y_hat)))
        ):
            raise MeasurementError(
                f"estimator {self.estimator.name!r}: update returned shapes {q_hat.shape}, {y_hat.shape}; "
                f"expected two finite arrays of shape ({n},)"
            )
        return q_hat, y_hat

    def command(self, acceleration):
        """Hand the controller's commanded acceleration (n,) (m/s^2) to the estimator."""
        self._call("command", _frozen(acceleration))

    def _call(self, method, *args):
        """``estimator.<method>(*args)``; an exception other than a MeasurementError becomes one, with its place."""
        try:
            return getattr(self.estimator, method)(*args)
        except MeasurementError:
            raise
        except Exception as exc:
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            where = f" ({Path(tb.filename).name}:{tb.lineno})"
            raise MeasurementError(
                f"estimator {self.estimator.name!r}.{method} raised {type(exc).__name__}: {exc}{where}"
            ) from exc


def _frozen(a):
    """A read-only float copy of ``a``."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out
