"""Fixtures of the dynamics tests: the seed scenario of SEED_CASES.md.

The numbers are read from the bundled ``studies/seed_cases.toml`` (plain
``tomllib``, not the study machinery), and the objects are built with the
``dynamics`` API only.
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import dynamics
import reduction

#: The bundled seed study (read by path: the ``studies`` name can resolve to
#: the ``tests/studies`` folder when the repository root is not on sys.path).
SEED_TOML = Path(__file__).resolve().parents[2] / "studies" / "seed_cases.toml"


@dataclass(frozen=True)
class SeedScenario:
    """The seed's arm, task, gains, time step and initial state (case A)."""

    model: dynamics.NaturalCoordinateModel
    servo: dynamics.PointTracking
    q0: np.ndarray
    y0: np.ndarray
    h: float
    duration: float
    P: float
    D: float

    def ctc_step(self, **kwargs):
        """A :class:`dynamics.CTCStep` with the seed's gains and time step."""
        return dynamics.CTCStep(self.model, self.servo, self.P, self.D, self.h, **kwargs)

    def run(self, **kwargs):
        """Closed loop of case A (no limits, no strategy), 10 s."""
        return reduction.simulate(
            reduction.RunSetup(
                self.model, self.servo, self.q0, self.y0, h=self.h, duration=self.duration, P=self.P, D=self.D, **kwargs
            )
        )


@pytest.fixture(scope="session")
def seed():
    """The seed scenario, numbers from ``studies/seed_cases.toml``."""
    with SEED_TOML.open("rb") as f:
        scenario = tomllib.load(f)["scenario"]
    model = dynamics.two_link_arm(**scenario["system_params"])
    trajectory = dict(scenario["trajectory"])
    path = dynamics.make_path(trajectory.pop("kind"), **trajectory)
    servo = dynamics.PointTracking(model.n, model.point_names.index("end"), path)
    return SeedScenario(
        model=model,
        servo=servo,
        q0=np.asarray(scenario["initial_state"]["q"], dtype=float),
        y0=np.asarray(scenario["initial_state"]["y"], dtype=float),
        h=float(scenario["h"]),
        duration=float(scenario["duration"]),
        P=float(scenario["gains"]["P"]),
        D=float(scenario["gains"]["D"]),
    )


@pytest.fixture(scope="session")
def seed_run_a(seed):
    """Case A over the full 10 s (about 1 s of wall time)."""
    result = seed.run()
    assert result.status == "ok", result.message
    return result
