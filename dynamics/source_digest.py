"""The digest of a set of source files, read again only when one of them changes.

Run ids hash the sources that compute a run (a strategy's modules, the
kernels of its engine); a sweep asks for them once per run, so the files are
hashed once and afterwards only their ``stat`` stamps (modification time in
ns, size) are compared.
"""

from __future__ import annotations

import hashlib
import os

#: ``{paths: (stamps, digest)}``.
_cache = {}


def stamps(paths):
    """``((st_mtime_ns, st_size), ...)`` of ``paths`` (raises ``OSError`` for a missing file)."""
    return tuple((st.st_mtime_ns, st.st_size) for st in map(os.stat, paths))


def files_digest(paths, length=16):
    """SHA-256 of the files ``paths`` in order, its first ``length`` hex digits.

    Parameters
    ----------
    paths : sequence of path-like
    length : int

    Returns
    -------
    str

    Raises
    ------
    OSError
        A file cannot be read.
    """
    key = tuple(os.fspath(p) for p in paths)
    now = stamps(key)
    cached = _cache.get(key)
    if cached is None or cached[0] != now:
        h = hashlib.sha256()
        for path in key:
            with open(path, "rb") as f:
                h.update(f.read())
        _cache[key] = cached = (now, h.hexdigest())
    return cached[1][:length]
