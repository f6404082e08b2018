"""Spreadsheet-safe text cells in the CSV files mrid writes (formula injection).

A spreadsheet opening a CSV runs a cell that starts with ``=``, ``+``, ``-`` or ``@``
(and, in some, a tab or carriage return) as a formula: a device named ``=cmd|calc``
in ``summary.csv`` would start a program.  Following the OWASP advice on CSV
injection, such a text cell is written with a leading single quote (``'=cmd|calc``),
which spreadsheets show as text.  Numbers are never touched: a numeric column, and a
text cell that is a plain number (``-1.5``, ``+3e-2``), stay numbers.  mrid's own
readers of these files drop the quote again (:func:`unguard_cell`).
"""

from __future__ import annotations

import re
from typing import Any

#: first characters a spreadsheet reads as the start of a formula
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")

_PLAIN_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def guard_cell(value: Any) -> Any:
    """``value`` with a leading ``'`` when it is text a spreadsheet would run as a formula."""
    if isinstance(value, str) and value.startswith(FORMULA_STARTS) and not _PLAIN_NUMBER.fullmatch(value):
        return "'" + value
    return value


def unguard_cell(value: Any) -> Any:
    """The text :func:`guard_cell` was given (its leading quote dropped)."""
    if isinstance(value, str) and value.startswith("'") and value[1:].startswith(FORMULA_STARTS):
        return value[1:]
    return value


def spreadsheet_safe(frame: Any) -> Any:
    """A copy of a pandas DataFrame with every text cell passed through :func:`guard_cell`.

    Only object (text) columns are looked at; numeric, boolean and datetime columns
    are returned as they are.
    """
    out = frame.copy()
    for name in out.columns:
        if out[name].dtype == object or str(out[name].dtype) in ("string", "str"):
            out[name] = out[name].map(guard_cell)
    return out


def spreadsheet_unsafe(frame: Any) -> Any:
    """Undo :func:`spreadsheet_safe` on a frame read back from mrid's CSV."""
    out = frame.copy()
    for name in out.columns:
        if out[name].dtype == object or str(out[name].dtype) in ("string", "str"):
            out[name] = out[name].map(unguard_cell)
    return out
