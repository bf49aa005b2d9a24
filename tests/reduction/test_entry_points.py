"""Strategies from installed packages: the ``servoreduce.strategies`` entry-point group."""

import sys

import pytest

from reduction import registry


@pytest.fixture
def installed_package(tmp_path, monkeypatch):
    """A distribution on sys.path with one good and one broken entry point."""
    (tmp_path / "ep_pkg.py").write_text(
        "from reduction import Reduction, ReductionStrategy\n"
        "class HoldAll(ReductionStrategy):\n"
        "    name = 'hold-all'\n"
        "    def reduce(self, task):\n"
        "        held, values = task.clamped()\n"
        "        import numpy as np\n"
        "        return Reduction(held | True, np.clip(task.u_trial, task.lower, task.upper), np.zeros((0, task.l)))\n"
    )
    dist = tmp_path / "ep_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[servoreduce.strategies]\nhold-all = ep_pkg:HoldAll\nbroken = ep_pkg_missing:Nope\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_entry_points_done", False)
    monkeypatch.setattr(registry, "_registry", dict(registry._registry))
    monkeypatch.setattr(registry, "_unavailable", dict(registry._unavailable))
    yield
    sys.modules.pop("ep_pkg", None)


def test_entry_point_strategy_is_registered_and_a_broken_one_listed(installed_package):
    cls, origin = registry.registered()["hold-all"]
    assert cls.__name__ == "HoldAll" and origin == "entry point ep_pkg:HoldAll"
    assert "broken" in registry.unavailable() and "ModuleNotFoundError" in registry.unavailable()["broken"]
    assert registry.get_strategy("hold-all") is cls
    with pytest.raises(KeyError, match="broken.*ModuleNotFoundError"):
        registry.get_strategy("broken")
