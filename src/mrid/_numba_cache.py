"""Keep numba's on-disk cache working where mrid is installed read-only.

numba caches compiled kernels (``cache=True``) next to the source, in ``__pycache__``;
when that is not writable (a system or container site-packages) it falls back to a
user-wide directory (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``), and when that is
not writable either (a read-only home, e.g. a container user without one) every
kernel decorated with ``cache=True`` fails with "cannot cache function ... no locator
available".  :func:`configure` runs before numba is imported (``mrid/__init__.py``)
and, only in that last case, points ``NUMBA_CACHE_DIR`` at a per-user directory under
the system temporary directory.  A ``NUMBA_CACHE_DIR`` set by the user always wins.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _writable(path: Path) -> bool:
    """True when ``path`` (or its nearest existing parent) can be written."""
    p = path
    while not p.exists():
        if p.parent == p:
            return False
        p = p.parent
    return os.access(p, os.W_OK)


def numba_user_cache_dir() -> Path:
    """numba's user-wide cache directory (its ``appdirs`` rule, without importing numba)."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / "numba" / "numba" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "numba"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"


def fallback_cache_dir() -> Path:
    """The directory used when neither the package nor the user cache is writable."""
    uid = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"mrid-numba-cache-{uid}"


def choose_cache_dir(package: Path = _PACKAGE, user_cache: Path | None = None) -> Path | None:
    """The ``NUMBA_CACHE_DIR`` mrid needs to set, or None when numba copes on its own."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    if _writable(package / "models" / "__pycache__"):
        return None
    try:
        user = numba_user_cache_dir() if user_cache is None else user_cache
    except (KeyError, RuntimeError):  # no home directory at all
        user = None
    if user is not None and _writable(user):
        return None
    return fallback_cache_dir()


def configure() -> None:
    """Set ``NUMBA_CACHE_DIR`` if the default cache locations are all read-only."""
    target = choose_cache_dir()
    if target is None:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before mrid: its config has already read the variable
        numba.config.CACHE_DIR = str(target)
