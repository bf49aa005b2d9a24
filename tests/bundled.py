"""Bundled scenarios for the tests of ``dynamics`` and ``reduction``, without ``studies``.

The numbers are read from the bundled study files with plain ``tomllib`` and
the objects are built with the ``dynamics`` API only, so these tests do not
depend on the study machinery they sit below.
"""

import tomllib
from pathlib import Path

import numpy as np

from dynamics import make_path
from dynamics.systems import assemble, get_system
from reduction import RunSetup

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def scenario(study, label=None):
    """The scenario table of ``studies/<study>.toml``, merged with case ``label`` (dict)."""
    with (STUDIES / f"{study}.toml").open("rb") as f:
        spec = tomllib.load(f)
    sc = dict(spec["scenario"])
    for key, values in spec.get("axes", {}).get("product", {}).items():
        if "." not in key:  # the first grid point of each top-level axis
            sc[key] = values[0]
    if label is not None:
        sc.update({k: v for k, v in next(c for c in spec["cases"] if c["label"] == label).items() if k != "label"})
    return sc


def run_setup(study, label=None, **over):
    """The :class:`~reduction.RunSetup` of a bundled scenario, with overrides (fields of ``RunSetup``).

    Limits default to the scenario's (the first of a limits axis); the
    strategy is not part of a setup.
    """
    sc = scenario(study, label)
    system = get_system(sc.get("system", "two_link"))
    model = system.build(**sc.get("system_params", {}))
    traj = dict(sc["trajectory"])
    servo = system.servo(model, make_path(traj.pop("kind"), **traj))
    init = sc["initial_state"]
    q0 = np.asarray(init["q"], float) if "q" in init else assemble(model, servo, system.guess, init["offset"])
    kw = dict(
        model=model,
        servo=servo,
        q0=q0,
        y0=np.asarray(init["y"], float) if "y" in init else None,
        h=float(sc.get("h", 0.002)),
        duration=float(sc.get("duration", 10.0)),
        P=float(sc.get("gains", {}).get("P", 25.0)),
        D=float(sc.get("gains", {}).get("D", 10.0)),
        limits=sc.get("limits", np.inf),
        measurement=sc.get("measurement", {}).get("kind", "backward_difference"),
        priority=sc.get("priority"),
    )
    kw.update(over)
    return RunSetup(**kw)
