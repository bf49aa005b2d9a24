"""A cached kernel compiles again when a kernel it calls, in another file, changes (dynamics/compiled/cache.py)."""

import subprocess
import sys
import textwrap

CALLER = """
from numba import njit
import callee

@njit(cache=True)
def f():
    return callee.g() + 1
"""

RUN = """
import caller, callee
from dynamics.compiled.cache import forget_stale
{guard}
print(caller.f())
"""


def _run(folder, guard):
    code = RUN.format(guard="forget_stale([callee, caller])" if guard else "")
    env = {"PYTHONPATH": f"{folder}:.", "NUMBA_CACHE_DIR": str(folder / "cache"), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], cwd=".", env=env, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def _callee(folder, value):
    (folder / "callee.py").write_text(f"from numba import njit\n\n@njit(cache=True)\ndef g():\n    return {value}\n")


def test_an_edit_of_a_called_kernel_is_compiled_not_loaded_stale(tmp_path):
    (tmp_path / "caller.py").write_text(textwrap.dedent(CALLER))
    _callee(tmp_path, 1)
    assert _run(tmp_path, guard=True) == 2
    _callee(tmp_path, 5)  # caller.py untouched: numba's own check keeps its cached f
    assert _run(tmp_path, guard=True) == 6
    assert _run(tmp_path, guard=True) == 6  # and the new build is cached and kept
    _callee(tmp_path, 7)
    assert _run(tmp_path, guard=False) == 6  # without the guard: the stale build (why the guard exists)
