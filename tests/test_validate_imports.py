"""``servoreduce validate`` imports only what it needs to build and check the runs (issue 11, item 4).

In a fresh interpreter, validating a spec must leave numba, SciPy, pandas,
pyarrow, matplotlib, the QP libraries and Dask unimported: the kernels
compile at the first step, SciPy loads at the first solve, pandas with the
first stored run, and the run matrix is printed as plain text.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEED = "studies/seed_cases.toml"
HEAVY = ["numba", "scipy", "pandas", "pyarrow", "matplotlib", "cvxpy", "osqp", "clarabel", "daqp", "dask"]

PROGRAM = """
import contextlib, io, json, sys
from studies.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    rc = main(["validate", sys.argv[1]])
heavy = json.loads(sys.argv[2])
print(json.dumps({"rc": rc, "out": out.getvalue(), "loaded": [m for m in heavy if m in sys.modules]}))
"""


def validate_in_a_fresh_interpreter(spec):
    proc = subprocess.run(
        [sys.executable, "-c", PROGRAM, spec, json.dumps(HEAVY)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_validate_imports_no_numba_scipy_pandas_or_qp_library():
    got = validate_in_a_fresh_interpreter(SEED)
    assert got["rc"] == 0
    assert got["loaded"] == [], f"validate imported {got['loaded']}"


def test_validate_prints_the_run_matrix_it_printed_with_pandas():
    from studies.runner import run_id
    from studies.spec import load_spec

    _, scenarios = load_spec(ROOT / SEED)
    ids = [run_id(sc) for sc in scenarios]
    assert validate_in_a_fresh_interpreter(SEED)["out"] == (
        "seed_cases: 3 runs\n"
        "          run_id label  limits strategy\n"
        f"{ids[0]}     A     inf     none\n"
        f"{ids[1]}     B    0.04     none\n"
        f"{ids[2]}     C    0.04     seed\n"
    )
