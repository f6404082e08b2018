"""How a delimited text file is written: separator, decimal mark, header line, comments.

The first 64 KiB of the file are looked at (UTF-8 with or without a byte-order
mark, any line ending); pandas parses the whole file with what is found here.
Candidates are ``,`` ``;`` tab ``|`` and runs of whitespace: the first that splits
the header line and the first data lines into the same number (> 1) of fields wins.
A decimal comma is detected when number-like fields are written ``1,25`` and none
``1.25``.  Lines starting with ``#`` (and blank lines) are comments.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from ..exceptions import LoopFormatError

WHITESPACE = r"\s+"
SEPARATORS = (",", ";", "\t", "|")
#: --sep spellings -> separator
SEP_NAMES = {",": ",", "comma": ",", ";": ";", "semicolon": ";", "tab": "\t", "\\t": "\t",
             "\t": "\t", "|": "|", "pipe": "|", "space": WHITESPACE, "whitespace": WHITESPACE,
             " ": WHITESPACE}
SAMPLE_CHARS = 64 * 1024
_COMMA_NUMBER = re.compile(r"[+-]?\d+,\d+([eE][+-]?\d+)?")
_DOT_NUMBER = re.compile(r"[+-]?(\d+\.\d*|\.\d+)([eE][+-]?\d+)?")
_NUMBER = re.compile(r"[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?|[+-]?(inf|nan)", re.IGNORECASE)


@dataclass(frozen=True)
class Dialect:
    """Separator, decimal mark and layout of a text loop file.

    Attributes
    ----------
    sep : str
        ``","``, ``";"``, ``"\\t"``, ``"|"`` or :data:`WHITESPACE`.
    decimal : str
        ``"."`` or ``","``.
    header_line : int
        0-based index of the first line that is not blank or a comment.
    first_fields : list of str
        That line split into fields (the header, when ``has_header``).
    has_header : bool
        False when that line is all numbers (a headerless file).
    comments : bool
        Comment lines below the header seen in the sample.
    """

    sep: str
    decimal: str
    header_line: int
    first_fields: list[str]
    has_header: bool
    comments: bool

    @property
    def first_data_line(self) -> int:
        """1-based file line of the first data row (line numbers in messages)."""
        return self.header_line + (2 if self.has_header else 1)

    def describe(self) -> str:
        """``sep ';', decimal ','`` for logs."""
        sep = {"\t": "tab", WHITESPACE: "whitespace"}.get(self.sep, self.sep)
        return f"separator {sep!r}, decimal {self.decimal!r}"


def read_sample(path: Path, where: str) -> list[str]:
    """The first lines of a text file (BOM dropped, line endings normalised)."""
    try:
        with open(path, encoding="utf-8-sig", newline=None) as fh:
            text = fh.read(SAMPLE_CHARS)
            more = bool(fh.read(1))
    except UnicodeDecodeError:
        raise LoopFormatError(f"{where}: not a text (UTF-8) file") from None
    text = text.lstrip("\ufeff")  # a file saved twice with a BOM: the header starts after both
    lines = text.split("\n")
    return lines[:-1] if more and len(lines) > 1 else lines


def split_fields(line: str, sep: str) -> list[str]:
    """Fields of one line (quotes respected)."""
    if sep == WHITESPACE:
        return line.split()
    return next(csv.reader([line], delimiter=sep), [])


def _choose_sep(head: str, data: list[str], sep: str | None, where: str, line: int) -> str:
    candidates = (sep,) if sep is not None else (*SEPARATORS, WHITESPACE)
    for c in candidates:
        n = len(split_fields(head, c))
        if n > 1 and all(len(split_fields(d, c)) == n for d in data):
            return c
    if sep is not None:
        name = {"\t": "tab", WHITESPACE: "whitespace"}.get(sep, sep)
        raise LoopFormatError(f"{where}: line {line}: separator {name!r} (--sep) does not split "
                              "the header and the data lines into the same number of columns")
    raise LoopFormatError(
        f"{where}: line {line}: cannot tell the separator: none of ',', ';', tab, '|' or "
        f"whitespace splits {head[:60]!r} and the next lines into the same number of columns "
        "(give --sep)")


def _choose_decimal(data: list[str], sep: str) -> str:
    fields = [f.strip() for d in data for f in split_fields(d, sep)]
    comma = any(_COMMA_NUMBER.fullmatch(f) for f in fields)
    dot = any(_DOT_NUMBER.fullmatch(f) for f in fields)
    return "," if comma and not dot else "."


def detect_dialect(lines: list[str], where: str, *, sep: str | None = None,
                   decimal: str | None = None) -> Dialect:
    """Separator, decimal mark and header line of a file from its first lines.

    Parameters
    ----------
    lines : list of str
        The file's first lines (:func:`read_sample`).
    where : str
        File name for messages.
    sep, decimal : str, optional
        Forced separator (a key of :data:`SEP_NAMES`) or decimal mark.
    """
    if sep is not None:
        if sep not in SEP_NAMES:
            raise LoopFormatError(f"{where}: --sep {sep!r} is not one of ',', ';', tab, '|', "
                                  "whitespace")
        sep = SEP_NAMES[sep]
    if decimal is not None and decimal not in (".", ","):
        raise LoopFormatError(f"{where}: --decimal {decimal!r} is not '.' or ','")
    content = [i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not content:
        raise LoopFormatError(f"{where}: empty file (no header line)")
    first = content[0]
    data = [lines[i] for i in content[1:51]]
    sep = _choose_sep(lines[first], data, sep, where, first + 1)
    if decimal is None:
        decimal = _choose_decimal(data, sep)
    fields = split_fields(lines[first], sep)
    has_header = not all(_NUMBER.fullmatch(f.strip()) for f in fields)
    # comment lines below the header need pandas' C engine (pyarrow has no comment option)
    comments = any(ln.lstrip().startswith("#") for ln in lines[first:])
    return Dialect(sep, decimal, first, fields, has_header, comments)
