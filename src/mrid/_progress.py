"""Progress on stderr for long operations (multi-start fits, sweeps, reports).

A :class:`Progress` draws one ``\\r``-rewritten line on stderr when stderr is a
terminal and the user did not ask for quiet (``mrid -q``); in a pipe, a file or a
test runner it draws nothing.  Every message also goes to the ``mrid`` logger at
INFO level, so ``mrid -v`` shows the stages as ordinary log lines wherever stderr
goes.  No dependency beyond the standard library.

>>> with Progress("fit", total=3, quiet=True) as bar:   # doctest: +SKIP
...     bar.advance(message="local search 1/3")
"""

from __future__ import annotations

import logging
import sys
import time
from typing import IO, Any

log = logging.getLogger("mrid")

_WIDTH = 24


def stream_is_terminal(stream: IO[str] | None = None) -> bool:
    """Whether ``stream`` (default: stderr) is attached to a terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a real file
        return False


class Progress:
    """A one-line progress display: a bar when the number of steps is known, else a stage line.

    Parameters
    ----------
    label : str
        What is running, e.g. ``"fit"`` or ``"report"``.
    total : int, optional
        Number of steps; None for an open-ended sequence of stage messages.
    quiet : bool
        Never draw (``mrid -q``, or ``--json`` output).
    stream : file-like, optional
        Where to draw (default: stderr).  Drawing happens only on a terminal.

    Notes
    -----
    The object is callable with a message, so it can be passed directly as the
    ``progress=`` callback of :func:`mrid.fitting.fit_global`.
    """

    def __init__(self, label: str, total: int | None = None, *, quiet: bool = False,
                 stream: IO[str] | None = None) -> None:
        self.label = label
        self.total = total
        self.done = 0
        self.message = ""
        self.stream = sys.stderr if stream is None else stream
        self.enabled = not quiet and stream_is_terminal(self.stream)
        self._t0 = time.perf_counter()
        self._drawn = 0

    # ---- updates --------------------------------------------------------------------------
    def __call__(self, message: str) -> None:
        """Show a stage message without advancing (the fit's ``progress=`` callback)."""
        self.message = message
        log.info("%s: %s", self.label, message)
        self._draw()

    def advance(self, steps: int = 1, message: str | None = None) -> None:
        """Count ``steps`` finished steps, optionally with a new stage message."""
        self.done += steps
        if message is not None:
            self.message = message
            log.info("%s: %s", self.label, message)
        self._draw()

    def close(self) -> None:
        """Erase the line (the command's own output follows on stdout)."""
        if self.enabled and self._drawn:
            self.stream.write("\r" + " " * self._drawn + "\r")
            self.stream.flush()
            self._drawn = 0
        log.debug("%s: %.2f s", self.label, self.elapsed)

    @property
    def elapsed(self) -> float:
        """Seconds since the display was created [s]."""
        return time.perf_counter() - self._t0

    # ---- context manager ------------------------------------------------------------------
    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- drawing --------------------------------------------------------------------------
    def line(self) -> str:
        """The text of the current line (without the carriage return)."""
        head = f"mrid {self.label}"
        if self.total:
            frac = min(max(self.done / self.total, 0.0), 1.0)
            filled = int(round(frac * _WIDTH))
            head += f" [{'#' * filled}{'.' * (_WIDTH - filled)}] {self.done}/{self.total}"
        head += f" {self.elapsed:5.1f} s"
        return f"{head}  {self.message}" if self.message else head

    def _draw(self) -> None:
        if not self.enabled:
            return
        text = self.line()[:119]
        pad = max(self._drawn - len(text), 0)
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._drawn = len(text)


def progress(label: str, total: int | None = None, *, quiet: bool = False) -> Progress:
    """A :class:`Progress` on stderr (drawn only on a terminal and when not ``quiet``)."""
    return Progress(label, total, quiet=quiet)
