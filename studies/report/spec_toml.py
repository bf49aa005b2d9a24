"""A study spec, as ``manifest.json`` records it, written back as TOML for the report."""

from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_NONFINITE = {"inf": "inf", "-inf": "-inf", "nan": "nan", "Infinity": "inf", "-Infinity": "-inf", "NaN": "nan"}

NULL_NOTE = (
    "null in manifest.json (not set, or a non-finite number such as inf in a manifest written before "
    "non-finite numbers were kept)"
)


def _toml_key(k):
    return k if _BARE.match(k) else json.dumps(k)


def _toml_value(v):
    if v is None:
        return "null"  # not TOML: an old manifest's non-finite number
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == math.inf else "-inf" if v == -math.inf else "nan" if math.isnan(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return _NONFINITE.get(v, None) or json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    return json.dumps(str(v))


def _empty(v):
    return isinstance(v, (list, dict)) and not v


def _is_table_array(v):
    return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)


def _assignments(d):
    """``key = value`` lines of a table's entries, and a comment for each null."""
    lines = [f"{_toml_key(k)} = {_toml_value(x)}" for k, x in d.items() if not _empty(x) and x is not None]
    return lines + [f"# {_toml_key(k)}: {NULL_NOTE}" for k, x in d.items() if x is None]


def _table(lines, path, d):
    """Append table ``[path]`` (or its sub-tables, when every entry is a table) to ``lines``."""
    if d and all(isinstance(x, dict) for x in d.values()):
        for k, x in d.items():
            if not _empty(x):
                _table(lines, f"{path}.{_toml_key(k)}", x)
        return
    if all(_empty(x) for x in d.values()):
        return
    lines.extend(["", f"[{path}]"])
    lines.extend(_assignments(d))


def spec_toml(spec):
    """A spec (as ``manifest.json`` records it) written back as TOML, empty tables and lists left out.

    Parameters
    ----------
    spec : dict

    Returns
    -------
    str
        TOML that :func:`studies.spec.parse_spec` reads into the same study
        (``null``, which old manifests wrote for ``inf``, is shown as is).
    """
    lines = []
    for k, v in spec.items():
        if not isinstance(v, dict) and not _is_table_array(v) and not _empty(v):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in spec.items():
        if isinstance(v, dict) and not _empty(v):
            _table(lines, _toml_key(k), v)
        elif _is_table_array(v):
            for item in v:
                lines.extend(["", f"[[{_toml_key(k)}]]"])
                lines.extend(_assignments(item))
    return "\n".join(lines).strip() + "\n"
