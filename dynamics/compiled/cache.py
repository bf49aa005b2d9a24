"""Numba's on-disk cache of compiled kernels, kept in step with the sources a kernel calls into.

numba invalidates a cached kernel when the file that defines it changes, not
when a kernel it calls (in another file) does: after an edit of
:mod:`dynamics.compiled.inplace`, the cached closed loop of :mod:`reduction.loop.compiled.loop`
would still run the old code.  :func:`forget_stale` closes that gap: each
cache index gets a stamp file with the digest of every source the kernels
are built from, and an index whose stamp differs is removed before its first
call, so the kernel compiles again.  It reads the index path from numba's
internals; if they change, nothing is removed (the old behaviour).
"""

from __future__ import annotations

import hashlib
import inspect
import os

from numba.core.registry import CPUDispatcher


def index_path(dispatcher):
    """Path of a kernel's cache index file, or None where numba's internals differ."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    return getattr(cache_file, "_index_path", None)


def dispatchers(*modules):
    """The cached numba kernels (dispatchers) defined in ``modules`` (not those they import)."""
    return [
        obj
        for m in modules
        for obj in vars(m).values()
        if isinstance(obj, CPUDispatcher) and getattr(obj.py_func, "__module__", m.__name__) == m.__name__
    ]


def source_digest(modules):
    """SHA-256 (hex) of the source files of ``modules``, in order: what a cached kernel was built from.

    Parameters
    ----------
    modules : sequence of module

    Returns
    -------
    str
    """
    return hashlib.sha256(b"".join(open(inspect.getfile(m), "rb").read() for m in modules)).hexdigest()


def forget_stale(modules, sources=()):
    """Remove the cache index of every kernel in ``modules`` built from other sources than the current ones.

    Parameters
    ----------
    modules : sequence of module
        The modules whose kernels call one another; the digest covers all
        their source files.
    sources : sequence of module
        Further modules the kernels read or call whose own kernels are kept
        in step elsewhere (their indexes are left alone; their sources enter
        the digest).
    """
    digest = source_digest([*modules, *sources])
    for kernel in dispatchers(*modules):
        index = index_path(kernel)
        if index is None:
            continue
        stamp = f"{index}.sources"
        try:
            with open(stamp) as f:
                if f.read() == digest:
                    continue
        except OSError:
            pass
        try:
            if os.path.exists(index):
                os.remove(index)
            os.makedirs(os.path.dirname(stamp), exist_ok=True)
            with open(stamp, "w") as f:
                f.write(digest)
        except OSError:  # a read-only cache: numba itself falls back to compiling in memory
            continue
