import numpy as np
import pytest

from studies.runner import build
from studies.spec import load_spec

SEED_SPEC = "studies/seed_cases.toml"


@pytest.fixture(scope="session")
def seed_scenarios():
    """The resolved cases A, B, C of the bundled seed study, by label."""
    _, scenarios = load_spec(SEED_SPEC)
    return {s.label: s for s in scenarios}


@pytest.fixture(scope="session")
def seed_results(seed_scenarios):
    """Closed-loop results of the seed cases A, B, C (about 1 s each)."""
    from reduction import simulate

    return {label: simulate(**build(sc)) for label, sc in seed_scenarios.items()}


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def isolated_registry(monkeypatch):
    """Every test starts from the built-in strategies; a plugin it loads is gone after it.

    No test can depend on another having registered a plugin first, so the
    suite passes in any order (``pytest-randomly`` shuffles it).
    """
    from reduction import registry

    monkeypatch.setattr(registry, "_registry", dict(registry._registry))
    monkeypatch.setattr(registry, "_unavailable", dict(registry._unavailable))
    monkeypatch.setattr(registry, "_loaded_files", dict(registry._loaded_files))


@pytest.fixture
def readme_plugin(tmp_path):
    """The README's plugin example written to a file and loaded (for this test only)."""
    from readme_examples import install_readme_plugin

    return install_readme_plugin(tmp_path)
