"""Atomic output: write to a temporary file beside the target, then rename.

A failed run never leaves a half-written file and never clobbers an existing one.
The temporary file is named ``.<target name>.<pid>.<random>.tmp``:

* an exception (or Ctrl-C) removes it;
* SIGTERM (and SIGHUP) remove every temporary file of this process, then the process
  ends with the signal as it would have without mrid;
* SIGKILL cannot be caught: the next write to the same target removes temporaries
  whose process no longer runs.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from .exceptions import InputError

_LIVE: set[Path] = set()  # temporaries of this process not yet renamed or removed
_SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s)
_installed: dict[int, object] = {}


def _on_signal(signum: int, frame: object) -> None:
    for tmp in list(_LIVE):
        with contextlib.suppress(OSError):
            tmp.unlink()
    _LIVE.clear()
    previous = _installed.get(signum, signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)  # type: ignore[operator]
        return
    signal.signal(signum, signal.SIG_DFL)  # end the way the signal would have ended us
    os.kill(os.getpid(), signum)


def _install_handlers() -> None:
    """Clean up on SIGTERM/SIGHUP; only from the main thread, keeping any handler already set."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in _SIGNALS:
        if signum in _installed:
            continue
        current = signal.getsignal(signum)
        if current is signal.SIG_IGN:
            continue
        _installed[signum] = current
        signal.signal(signum, _on_signal)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale(target: Path) -> list[Path]:
    """Remove temporaries of ``target`` left by processes that no longer run; returns them."""
    folder = target.parent if str(target.parent) else Path(".")
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(\d+)\.[^/]*\.tmp")
    removed: list[Path] = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        m = pattern.fullmatch(name)
        if m and int(m.group(1)) != os.getpid() and not _pid_alive(int(m.group(1))):
            with contextlib.suppress(OSError):
                (folder / name).unlink()
                removed.append(folder / name)
    return removed


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``target`` on success.

    On any exception, and on SIGTERM/SIGHUP, the temporary file is removed and
    ``target`` is left as it was.

    Raises
    ------
    InputError
        When the target's folder does not take a new file (permissions, read-only).
    """
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale(target)
    _install_handlers()
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=folder)
    except OSError as exc:  # name the file asked for, not the temporary one
        raise InputError(f"{target}: cannot write into {folder} ({exc.strerror or exc})") from None
    tmp_path = Path(tmp)
    _LIVE.add(tmp_path)
    try:
        os.close(fd)
        # mkstemp creates 0600; an output file gets the permissions open() would give it
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
    finally:
        _LIVE.discard(tmp_path)


def write_text_atomic(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
