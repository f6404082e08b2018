"""Keep numba's on-disk cache working where mrid is installed read-only.

numba caches compiled kernels (``cache=True``) next to the source, in ``__pycache__``;
when that is not writable (a system or container site-packages) it falls back to a
user-wide directory (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``), and when that is
not writable either (a read-only home, e.g. a container user without one) every
kernel decorated with ``cache=True`` fails with "cannot cache function ... no locator
available".  :func:`configure` runs before numba is imported (``mrid/__init__.py``)
and, only in that last case, points ``NUMBA_CACHE_DIR`` at a per-user directory under
the system temporary directory.  A ``NUMBA_CACHE_DIR`` set by the user always wins.

The cache is optional: when no location at all can be written (the temporary
directory neither), or a cache folder cannot even be looked at (an unreadable
``XDG_CACHE_HOME``), mrid warns once and numba compiles the kernels in memory at
every run (a slower start), instead of failing at import.
"""

from __future__ import annotations

import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

_PACKAGE = Path(__file__).resolve().parent


def _writable(path: Path) -> bool:
    """True when ``path`` (or its nearest existing parent) can be written.

    A parent that cannot be looked at (PermissionError) or a name too long means no.
    """
    try:
        p = path
        while not p.exists():
            if p.parent == p:
                return False
            p = p.parent
        return os.access(p, os.W_OK)
    except OSError:
        return False


def _usable(path: Path) -> bool:
    """True when ``path`` can be created and a file written in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def numba_user_cache_dir() -> Path:
    """numba's user-wide cache directory (its ``appdirs`` rule, without importing numba)."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / "numba" / "numba" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "numba"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"


def fallback_cache_dir() -> Path | None:
    """The directory used when neither the package nor the user cache is writable (None: no
    temporary directory can be written either)."""
    uid = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    try:
        return Path(tempfile.gettempdir()) / f"mrid-numba-cache-{uid}"
    except (OSError, FileNotFoundError):  # gettempdir found no writable directory
        return None


#: what :func:`choose_cache_dir` returns when no cache location can be written
NO_CACHE = Path("")


def choose_cache_dir(package: Path = _PACKAGE, user_cache: Path | None = None) -> Path | None:
    """The ``NUMBA_CACHE_DIR`` mrid needs to set, None when numba copes on its own, or
    :data:`NO_CACHE` when nothing can be written (compile without a cache)."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and _usable(Path(given)):
        return None
    if _writable(package / "models" / "__pycache__"):
        return None
    try:
        user = numba_user_cache_dir() if user_cache is None else user_cache
    except (KeyError, RuntimeError, OSError):  # no home directory at all
        user = None
    if user is not None and _writable(user):
        return None
    fallback = fallback_cache_dir()
    return fallback if fallback is not None and _usable(fallback) else NO_CACHE


def configure() -> None:
    """Set ``NUMBA_CACHE_DIR`` if the default cache locations are all read-only; compile
    without a cache (one warning) when no location can be written at all."""
    target = choose_cache_dir()
    if target is None:
        return
    if target == NO_CACHE:
        compile_without_cache()
        return
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before mrid: its config has already read the variable
        numba.config.CACHE_DIR = str(target)


class CacheWarning(UserWarning):
    """numba's on-disk cache cannot be used: kernels are compiled at every run."""


def compile_without_cache() -> None:
    """Make ``cache=True`` kernels compile in memory where numba finds no cache location.

    numba raises "cannot cache function ... no locator available" when a ``cache=True``
    function is decorated and no folder can be written; mrid's kernels are decorated at
    import, so that would end every command.  The cache is an optimisation: without a
    location the kernel is compiled and kept in memory, and one warning says so.
    """
    from numba.core import dispatcher

    original = dispatcher.Dispatcher.enable_caching
    if getattr(original, "_mrid_optional", False):
        return

    def enable_caching(self: Any) -> None:
        try:
            original(self)
        except RuntimeError:  # no locator: compile in memory, as without cache=True
            pass

    enable_caching._mrid_optional = True  # type: ignore[attr-defined]
    dispatcher.Dispatcher.enable_caching = enable_caching
    # filename "mrid", no source line: one line on stderr, "mrid:0: CacheWarning: ..."
    warnings.warn_explicit("numba's cache: no folder can be written (package, user cache, NUMBA_CACHE_DIR, "
                           "temporary directory); compiled kernels are not cached, so every run compiles "
                           "them again (a slower start)", CacheWarning, "mrid", 0)
