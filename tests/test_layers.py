"""The import graph: layers point down, strategies are algebra, nothing imports in a circle."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RANK = {"dynamics": 0, "reduction": 1, "studies": 2, "servoreduce": 3}
#: Modules of ``reduction`` that form the closed loop and may import ``dynamics``.
CLOSED_LOOP = {
    *("controller", "simulate", "result", "preview", "audit", "offline", "_offline_kernels", "__init__"),
    *("engine", "_loop"),  # the compiled closed loop
}


def imports(path):
    """``(module, imported)`` pairs of one file, relative imports resolved to absolute names."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name == "__init__.py":
        package = package.rsplit(".", 1)[0]
        base = package
    else:
        base = package.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parent = base.split(".")
                parent = parent[: len(parent) - (node.level - 1)]
                mod = ".".join(parent + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append(mod)
    return out


def modules():
    return sorted(p for top in RANK for p in (ROOT / top).rglob("*.py"))


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_points_up_a_layer(path):
    top = path.relative_to(ROOT).parts[0]
    up = [m for m in imports(path) if RANK.get(m.split(".")[0], -1) > RANK[top]]
    assert not up, f"{path.relative_to(ROOT)} imports {up} from a higher layer"


@pytest.mark.parametrize("path", sorted((ROOT / "reduction").rglob("*.py")), ids=lambda p: p.name)
def test_strategies_see_only_the_task(path):
    """Strategy modules are algebra on ServoTask: no dynamics, no closed loop."""
    if path.stem in CLOSED_LOOP:
        pytest.skip("closed-loop module")
    shared = ("dynamics.errors", "dynamics._lu")  # the exceptions, and a compiled LU (linear algebra, no physics)
    bad = [m for m in imports(path) if m.split(".")[0] == "dynamics" and m not in shared]
    bad += [m for m in imports(path) if m.split(".")[-1] in CLOSED_LOOP - {"__init__"} and m.startswith("reduction")]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_no_circular_imports_between_modules():
    names = {".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p for p in modules()}
    graph = {n: {m for m in imports(p) if m in names and m != n} for n, p in names.items()}
    graph = {n: {m for m in deps if not n.startswith(m + ".")} for n, deps in graph.items()}  # a package's own init

    def cycle_from(start):
        stack, seen = [(start, [start])], set()
        while stack:
            node, path = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    return path + [start]
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, path + [nxt]))
        return None

    cycles = [c for n in graph if (c := cycle_from(n))]
    assert not cycles, f"import cycles: {cycles[:3]}"


@pytest.mark.parametrize(
    "path",
    sorted(p for d in ("dynamics", "reduction") for p in (ROOT / "tests" / d).rglob("*.py"))
    + [ROOT / "tests" / "conftest.py", ROOT / "tests" / "bundled.py"],
    ids=lambda p: str(p.relative_to(ROOT / "tests")),
)
def test_tests_of_the_lower_layers_import_nothing_from_studies(path):
    """The tests of ``dynamics`` and ``reduction`` (and what they load) stand without ``studies``.

    The root conftest may name ``studies`` inside a fixture body (end-to-end tests use those); only a
    module-level import would load it for every test.
    """
    tree = ast.parse(path.read_text())
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    names = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in top if isinstance(n, ast.ImportFrom)]
    if path.parent.name in ("dynamics", "reduction"):  # their test files: nowhere, not even inside functions
        names = imports(path)
    assert not [m for m in names if m.split(".")[0] == "studies"], f"{path.relative_to(ROOT)} imports studies"
