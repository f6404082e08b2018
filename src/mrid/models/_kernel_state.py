"""Whether numba's on-disk cache holds a kernel, checked without importing numba.

A model with two exact implementations (numpy and a compiled kernel, e.g. the
n = 2 Bouc-Wen path) picks the compiled one when it costs little against the work
(cached on disk, a long input).  The check imports no numba: a first run without
compiled code must not pay numba's import to find out that it has none.

numba's cache (``numba.core.caching``) holds, per function, an index
``<module>.<qualname>-<line>.py<XY>.nbi`` in the first usable of:
``$NUMBA_CACHE_DIR/<dir>_<sha1 of dir>`` when that variable is set, else the
``__pycache__`` next to the source when writable, else the user-wide ``numba`` cache
directory (same sub-path).  An index older than its
source is stale (numba checks a hash of the source; the modification time is the
check that needs no read).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

from .._numba_cache import numba_user_cache_dir


def _cache_dir(source: Path) -> Path | None:
    """The directory numba caches the functions of ``source`` in (its locators' order)."""
    folder = str(source.parent)
    sub = f"{source.parent.name}_{hashlib.sha1(folder.encode()).hexdigest()}"
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / sub
    in_tree = source.parent / "__pycache__"
    if os.access(in_tree if in_tree.exists() else source.parent, os.W_OK):
        return in_tree
    try:
        return numba_user_cache_dir() / sub
    except (KeyError, RuntimeError):  # no home directory
        return None


def kernels_cached(source: Path, names: tuple[str, ...]) -> bool:
    """True when numba's on-disk cache holds a fresh index for every function ``names`` of ``source``."""
    folder = _cache_dir(source)
    try:
        stamp = source.stat().st_mtime
        entries = os.listdir(folder) if folder is not None else []
    except OSError:
        return False
    tag = f".py{sys.version_info.major}{sys.version_info.minor}"
    fresh = set()
    for entry in entries:
        stem, _, rest = entry.partition("-")
        if not (entry.endswith(".nbi") and tag in rest and stem.startswith(source.stem + ".")):
            continue
        try:
            if (folder / entry).stat().st_mtime >= stamp:
                fresh.add(stem[len(source.stem) + 1:])
        except OSError:
            continue
    return all(name in fresh for name in names)
