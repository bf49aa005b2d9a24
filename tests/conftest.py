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
