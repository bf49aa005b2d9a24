"""Fixtures of every test.  ``studies`` is imported only inside the fixtures of the end-to-end tests,
so the tests of ``dynamics`` and ``reduction`` run without it."""

import os

import numpy as np
import pytest

SEED_SPEC = "studies/seed_cases.toml"


@pytest.fixture(scope="session")
def seed_scenarios():
    """The resolved cases A, B, C of the bundled seed study, by label."""
    from studies.spec import load_spec

    _, scenarios = load_spec(SEED_SPEC)
    return {s.label: s for s in scenarios}


@pytest.fixture(scope="session")
def seed_results(seed_scenarios):
    """Closed-loop results of the seed cases A, B, C (about 1 s each)."""
    from reduction import simulate
    from studies.runner import build

    return {label: simulate(*build(sc)) for label, sc in seed_scenarios.items()}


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


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` run only with ``SERVOREDUCE_SLOW=1`` (a benchmark or a default test covers each)."""
    if os.environ.get("SERVOREDUCE_SLOW"):
        return
    skip = pytest.mark.skip(reason="slow: set SERVOREDUCE_SLOW=1 to run")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
