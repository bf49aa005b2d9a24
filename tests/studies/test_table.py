"""The plain-text run matrix of ``validate`` (:mod:`studies.table`) is the table pandas printed."""

from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studies.runner import flat_parameters, run_id
from studies.spec import load_spec
from studies.table import MISSING, run_matrix, varying_columns

ROOT = Path(__file__).resolve().parents[2]
SPECS = sorted((ROOT / "studies").glob("*.toml"))

pytestmark = pytest.mark.skipif(
    int(pd.__version__.split(".")[0]) < 3, reason="the table of pandas 3 (pandas 2 prints None in text columns)"
)


def as_runs(rows):
    """Rows as ``validate`` makes them: a run id and a label first."""
    return [{"run_id": f"{k:016x}", "label": "L" if k % 2 else "", **row} for k, row in enumerate(rows)]


def with_pandas(rows, n_rows):
    """What ``validate`` printed before: the varying columns of a DataFrame, its first rows."""
    frame = pd.DataFrame(rows)
    varying = [c for c in frame.columns if frame[c].astype(str).nunique() > 1 or c in ("run_id", "label")]
    return varying, frame[varying].head(n_rows).to_string(index=False)


def without_pandas(rows, n_rows):
    columns = varying_columns(rows)
    return columns, run_matrix(rows, columns, n_rows)


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_the_matrix_of_every_bundled_spec(path):
    _, scenarios = load_spec(path)
    rows = [{"run_id": run_id(s), **flat_parameters(s)} for s in scenarios]
    for n_rows in (10, len(rows)):
        assert without_pandas(rows, n_rows) == with_pandas(rows, n_rows)


CASES = {
    "floats trimmed alike": [{"a": 0.04}, {"a": float("inf")}, {"a": 1.25}],
    "tiny values in exponents": [{"a": 1e-9}, {"a": 2.0}],
    "huge and long values in exponents": [{"a": 1.5e7}, {"a": 0.123456}],
    "int column": [{"a": 1}, {"a": 22}],
    "ints with a missing value are floats": [{"a": 1}, {}],
    "bools": [{"a": True}, {"a": False}],
    "bools with None": [{"a": True}, {"a": None}, {}],
    "texts with None and missing": [{"a": "x"}, {"a": None}, {}],
    "all None": [{"a": None, "b": 1}, {"a": None, "b": 2}],
    "mixed objects": [{"a": "s"}, {"a": 0.25}, {"a": None}, {"a": 3}, {"a": True}, {"a": float("inf")}],
    "escapes": [{"a\tb": "x\ny"}, {"a\tb": "z"}],
    "long JSON text": [{"a": "[0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588]"}, {"a": "[1.0]"}],
    "no varying column": [{"x": 1.0}, {"x": 1.0}],
}


@pytest.mark.parametrize("rows", CASES.values(), ids=CASES.keys())
@pytest.mark.parametrize("n_rows", [10, 1, 0, -1])
def test_column_types_and_formats_as_pandas(rows, n_rows):
    rows = as_runs(rows)
    assert without_pandas(rows, n_rows) == with_pandas(rows, n_rows)


VALUES = st.one_of(
    st.floats(allow_nan=False, allow_infinity=True, width=64),
    st.floats(min_value=-1e3, max_value=1e3).map(lambda x: round(x, 3)),
    st.integers(-(10**9), 10**9),
    st.booleans(),
    st.text(st.sampled_from("ab 0.,[]-\t"), max_size=8),
    st.none(),
    st.just(MISSING),
)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.dictionaries(st.sampled_from(["a", "b", "c"]), VALUES), min_size=1, max_size=6),
    st.integers(-2, 7),
)
def test_random_matrices_as_pandas(rows, n_rows):
    rows = as_runs([{k: v for k, v in row.items() if v is not MISSING} for row in rows])
    assert without_pandas(rows, n_rows) == with_pandas(rows, n_rows)


@pytest.mark.parametrize("rows", CASES.values(), ids=CASES.keys())
def test_every_column_varying_or_not_as_pandas(rows):
    rows = as_runs(rows)
    frame = pd.DataFrame(rows)
    assert run_matrix(rows, list(frame.columns), 10) == frame.to_string(index=False)
