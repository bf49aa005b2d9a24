"""Varying a study without editing it: ``--set PATH=VALUE`` overrides (``--filter``: :mod:`studies.filters`).

An override writes one value into the spec's data before it is validated, so it
is checked like the spec itself: ``scenario.limits=0.03``,
``scenario.measurement.noise=1e-5``, ``'axes.product.limits=[0.02, 0.04]'``,
``'axes.product.trajectory.speed=[1.0, 3.0]'`` (under ``axes.product`` and
``axes.zip`` the rest of the path is the swept field's own dotted path),
``repeat=3``, ``'strategies=[{name = "qp"}]'``.  The value is read as a TOML
value; a bare word that is not one (``five_bar``) is taken as a string.

"""

from __future__ import annotations

import tomllib

from dynamics.errors import SpecError

#: Tables whose keys are dotted field paths themselves.
PATH_TABLES = ("axes.product", "axes.zip")


def parse_value(text):
    """A TOML value (``0.03``, ``[0.02, 0.04]``, ``true``, ``"x"``), else ``text`` as a string.

    Raises
    ------
    SpecError
        If ``text`` holds more than one value: a line break outside a string,
        or TOML that also defines other keys or tables
        (``'0.03\n[resources]\nmax_steps = 1'`` would set limits and drop the rest).
    """
    try:
        doc = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        if "\n" in text or "\r" in text:
            raise SpecError("expected one TOML value on one line") from None
        return text.strip()
    if set(doc) != {"v"}:
        raise SpecError(f"expected one TOML value, got more ({sorted(set(doc) - {'v'})} as well)")
    return doc["v"]


def _keys(path):
    """The nested keys of an override path; the swept field stays whole under ``axes.product``/``axes.zip``."""
    for table in PATH_TABLES:
        if path.startswith(table + ".") and len(path) > len(table) + 1:
            return [*table.split("."), path[len(table) + 1 :]]
    return path.split(".")


def apply_overrides(data, overrides):
    """``data`` (a spec as read from TOML) with each ``PATH=VALUE`` of ``overrides`` written in.

    Raises
    ------
    SpecError
        An item without ``=`` or a path through a value that is not a table.
    """
    for item in overrides:
        path, sep, text = item.partition("=")
        path = path.strip()
        if not sep or not path or any(not k for k in path.split(".")):
            raise SpecError(f"--set {item!r}: expected PATH=VALUE, e.g. scenario.limits=0.03")
        keys = _keys(path)
        node = data
        for depth, key in enumerate(keys[:-1]):
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                where = ".".join(keys[: depth + 1])
                raise SpecError(f"--set {item!r}: {where} is a {type(node).__name__}, not a table")
        try:
            node[keys[-1]] = parse_value(text)
        except SpecError as exc:
            raise SpecError(f"--set {item!r}: {exc}") from None
    return data
