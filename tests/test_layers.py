"""The import graph: layers point down, strategies are algebra, nothing imports in a circle."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The layers, one folder each, lowest first: a module imports from its own layer or a lower one.
#: A module's layer is the deepest folder of this list that holds it (``reduction/qp/`` is in ``reduction``).
LAYERS = (
    "dynamics",  # physics; dynamics/compiled/ is its compiled face, inside the layer
    "reduction",  # the strategies: algebra on the ServoTask they are handed
    "reduction.loop.compiled",  # the compiled closed loop, beneath the loop that chooses it
    "reduction.loop",  # the closed loop
    "reduction.offline",  # the offline optimum (beside the loop, not above or below it)
    "studies",
    "servoreduce",
)
RANK = {"dynamics": 0, "reduction": 1, "reduction.loop.compiled": 2, "reduction.loop": 3, "reduction.offline": 3}
RANK |= {"studies": 4, "servoreduce": 5}
TOPS = ("dynamics", "reduction", "studies", "servoreduce")
#: What of :mod:`dynamics` a strategy module may import: the exceptions and the shared tolerances.
STRATEGY_MAY_IMPORT = ("dynamics.errors", "dynamics.tolerances")


def layer(module):
    """The layer of a dotted module name (None outside the project)."""
    found = [name for name in LAYERS if module == name or module.startswith(name + ".")]
    return max(found, key=len) if found else None


def module_name(path):
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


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
    return sorted(p for top in TOPS for p in (ROOT / top).rglob("*.py"))


def reexports(path, imported):
    """A package's ``__init__`` may re-export its own subpackages (``reduction`` re-exports ``reduction.loop``)."""
    return path.name == "__init__.py" and imported.startswith(module_name(path) + ".")


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_points_up_a_layer_or_sideways(path):
    own = layer(module_name(path))
    bad = [
        m
        for m in imports(path)
        if (other := layer(m)) is not None and other != own and RANK[other] >= RANK[own] and not reexports(path, m)
    ]
    assert not bad, f"{path.relative_to(ROOT)} ({own}) imports {bad} from a layer not below it"


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_compiled_physics_is_used_through_its_face(path):
    """Outside :mod:`dynamics`, the compiled physics is imported from ``dynamics.compiled``, not its modules."""
    if layer(module_name(path)) == "dynamics":
        pytest.skip("inside dynamics")
    bad = [m for m in imports(path) if m.startswith("dynamics.compiled.")]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


@pytest.mark.parametrize("path", sorted((ROOT / "reduction").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_strategies_see_only_the_task(path):
    """Strategy modules (the ``reduction`` layer) are algebra on ServoTask: of the physics, errors and tolerances."""
    if layer(module_name(path)) != "reduction" or path.name == "__init__.py" and path.parent.name == "reduction":
        pytest.skip("closed loop, offline optimum, or the package's re-exports")
    if path.relative_to(ROOT).as_posix() == "reduction/registry.py":
        pytest.skip("the plugin loader, not a strategy: it registers a file's estimators too (dynamics.estimators)")
    bad = [m for m in imports(path) if m.split(".")[0] == "dynamics" and m not in STRATEGY_MAY_IMPORT]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_every_folder_of_a_package_is_in_a_layer():
    """A new subpackage lands in a layer by its folder; the layers named here exist."""
    for name in LAYERS:
        assert (ROOT / name.replace(".", "/") / "__init__.py").exists(), name
    for init in sorted(p for top in TOPS for p in (ROOT / top).rglob("__init__.py")):
        assert layer(module_name(init)) is not None, init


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
