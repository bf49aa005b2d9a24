"""The strategy registry: built-ins, installed entry points, loose plugin files.

* built-ins: :data:`BUILTINS`;
* installed packages: entry points of the group ``servoreduce.strategies``
  whose object is a :class:`~reduction.base.ReductionStrategy` subclass;
* loose files: :func:`load_plugin` imports a ``.py`` file and registers every
  strategy class it defines.

A plugin that fails to import is recorded in :func:`unavailable` with the
reason; it never raises out of discovery.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import inspect
import sys
from pathlib import Path

from dynamics.entry_points import load_entry_points
from dynamics.errors import UnknownNameError
from dynamics.estimators import Estimator, register_estimator
from dynamics.source_digest import files_digest, stamps

from .base import ReductionStrategy
from .lex import Lexicographic
from .mpc import MPC
from .qp import BoxQP
from .rowdrop import RowDrop
from .seed import IgnoreLimits, SeedClampPriority
from .sns import TaskScaling
from .wls import WeightedLeastSquares

BUILTINS = (IgnoreLimits, SeedClampPriority, RowDrop, WeightedLeastSquares, BoxQP, Lexicographic, TaskScaling, MPC)
ENTRY_POINT_GROUP = "servoreduce.strategies"

BUILTIN_NAMES = frozenset(cls.name for cls in BUILTINS)

_registry = {cls.name: (cls, "built-in") for cls in BUILTINS}
_unavailable: dict[str, str] = {}
_loaded_files: dict[str, list[str]] = {}
_entry_points_done = False


def _register(cls, origin):
    """Register ``cls`` from ``origin``; None (a strategy is never refused here)."""
    _registry[cls.name] = (cls, origin)


def _discover_entry_points():
    global _entry_points_done
    if not _entry_points_done:
        _entry_points_done = True
        load_entry_points(ENTRY_POINT_GROUP, ReductionStrategy, _register, _unavailable)


def load_plugin(path, override=()):
    """Import a loose ``.py`` file and register the strategies and estimators it defines.

    The file's folder is appended to ``sys.path`` first, so the plugin can
    import helper modules kept beside it.  A strategy named like a built-in
    is refused (recorded in :func:`unavailable`) unless its name is in
    ``override`` (the spec's ``override_builtins``).

    Estimators (:class:`~dynamics.estimators.Estimator` subclasses) go to
    :func:`dynamics.estimators.register_estimator`, under the same rules.

    Returns
    -------
    list of str
        Names registered from the file (empty if it failed; see
        :func:`unavailable`).
    """
    path = Path(path).resolve()
    key = f"{path}|{','.join(sorted(override))}"
    if key in _loaded_files:
        return _loaded_files[key]
    names = []
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
        mod_name = f"servoreduce_plugin_{path.stem}_{digest}"
        spec = importlib.util.spec_from_file_location(mod_name, path)
        if spec is None:
            raise ImportError("not a Python file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[mod_name] = module
        folder = str(path.parent)
        if folder not in sys.path:  # a plugin may import the modules beside it
            sys.path.append(folder)
        spec.loader.exec_module(module)
    except Exception as exc:
        _unavailable[path.name] = f"plugin {path}: {type(exc).__name__}: {exc}"
        _loaded_files[key] = names
        return names
    names += _estimators_of(module, mod_name, path, digest, override)
    for obj in vars(module).values():
        if (
            inspect.isclass(obj)
            and issubclass(obj, ReductionStrategy)
            and obj.__module__ == mod_name
            and obj.name != ReductionStrategy.name
        ):
            if not isinstance(obj.parameters, dict) or not isinstance(obj.choices, dict):
                _unavailable[path.name] = (
                    f"plugin {path}: {obj.__name__}.parameters and .choices must be dicts "
                    f"(name -> default, name -> allowed values), got {type(obj.parameters).__name__}"
                )
                continue
            if obj.name in BUILTIN_NAMES and obj.name not in override:
                _unavailable[path.name] = (
                    f"plugin {path}: defines strategy {obj.name!r}, the name of a built-in; rename it, or list it "
                    f"in the spec's override_builtins = [{obj.name!r}] to replace the built-in"
                )
                continue
            obj.source_digest = digest
            _register(obj, f"plugin {path}")
            names.append(obj.name)
    if not names and path.name not in _unavailable:
        _unavailable[path.name] = f"plugin {path}: defines no ReductionStrategy or Estimator subclass"
    _loaded_files[key] = names
    return names


def _estimators_of(module, mod_name, path, digest, override):
    """Register the :class:`~dynamics.estimators.Estimator` subclasses ``module`` defines; their names."""
    names = []
    for obj in vars(module).values():
        if inspect.isclass(obj) and issubclass(obj, Estimator) and obj.__module__ == mod_name:
            obj.source_digest = digest
            why = register_estimator(obj, f"plugin {path}", override)
            if why:
                _unavailable[path.name] = f"plugin {path}: {why}"
            else:
                names.append(obj.name)
    return names


def get_strategy(name):
    """The strategy class registered as ``name``; the error lists the available ones."""
    if name not in _registry:
        _discover_entry_points()
    try:
        return _registry[name][0]
    except KeyError:
        why = f" ({_unavailable[name]})" if name in _unavailable else ""
        raise UnknownNameError(f"unknown strategy {name!r}{why}; available: {sorted(_registry)}") from None


def make_strategy(name, **params):
    """An instance of strategy ``name`` with ``params`` over its defaults."""
    return get_strategy(name)(**params)


def strategy_identity(cls):
    """A stable identity of a strategy class for run ids.

    Name, module and qualname and the hash of the module's source file (a
    loose plugin: of the file), so editing a strategy, built-ins included,
    changes its run ids and ``--resume`` recomputes its runs.
    """
    digest = getattr(cls, "source_digest", None)
    if digest:  # a loose file: its module name is generated, its source is the identity
        return f"{cls.name}:{cls.__qualname__}@{digest}"
    return f"{cls.name}:{cls.__module__}.{cls.__qualname__}@{_module_digest(cls)}"


def _module_digest(cls):
    """Hash of the sources ``cls``'s module runs: its file and the package modules it imports, transitively.

    A changed built-in, or a module it imports from its package (``mpc``'s
    ``mpc_model``, ``qp``'s backends, the strategy base), changes its runs' ids.
    """
    try:
        source = Path(inspect.getsourcefile(cls)).resolve()
        cached = _sources.get(source)
        if cached is None or cached[0] != stamps(cached[1]):  # an edited source, or a new import in one: read again
            paths = package_sources(source)
            _sources[source] = cached = (stamps(paths), paths)
        return files_digest(cached[1], 12)
    except (OSError, TypeError, SyntaxError):  # no source (a frozen install): the name alone
        return "nosource"


#: ``{module file: (stamps of its sources, sources)}``: a run id per run costs a few ``stat`` calls, not a parse.
_sources = {}


def package_sources(path):
    """``path`` and every module of its top-level package it imports, transitively (sorted paths).

    Imports are read from the source (:mod:`ast`), relative ones (``from .x import y``)
    and absolute ones within the same top-level package, so nothing is imported.
    """
    path = Path(path).resolve()
    root = next((p for p in path.parents if not (p / "__init__.py").exists()), path.parent)
    top = path.relative_to(root).parts[0]
    seen, todo = set(), [path]
    while todo:
        f = todo.pop()
        if f in seen or not f.exists():
            continue
        seen.add(f)
        package = f.parent.relative_to(root).parts
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom):
                base = package[: len(package) - node.level + 1] if node.level else ()
                mod = (*base, *(node.module.split(".") if node.module else ()))
                names = [mod, *((*mod, a.name) for a in node.names)]
            elif isinstance(node, ast.Import):
                names = [tuple(a.name.split(".")) for a in node.names]
            for mod in names:
                if mod and mod[0] == top:
                    todo += [root.joinpath(*mod).with_suffix(".py"), root.joinpath(*mod, "__init__.py")]
    return sorted(seen)


def registered():
    """``{name: (class, origin)}`` of every available strategy."""
    _discover_entry_points()
    return dict(_registry)


def unavailable():
    """``{name: reason}`` of plugins that could not be loaded."""
    _discover_entry_points()
    return dict(_unavailable)


def variants():
    """``[(name, params)]``: every strategy with its defaults, and each listed choice.

    A strategy's ``choices`` (e.g. the QP backends) each give one more
    variant; the conformance suite and the bundled studies run them all.
    """
    out = []
    for name, (cls, _) in registered().items():
        out.append((name, {}))
        for key, allowed in cls.choices.items():
            out.extend((name, {key: v}) for v in allowed if v != cls.parameters.get(key))
    return out
