"""Test conditions written into file names, read through a regular expression.

``pattern`` is matched against the whole file name; its named groups among
``current`` [A], ``amplitude`` [displacement unit], ``frequency`` [Hz] and ``test``
give the record's conditions.  ``decimal_mark`` stands for the decimal point in
the captured numbers (``"x"``: ``0x25`` -> 0.25).
"""

from __future__ import annotations

import re

from ..exceptions import LoopFormatError
from ..limits import safe_pattern

NAME_GROUPS = ("current", "amplitude", "frequency", "test")
#: every file not starting with a dot; test id = name without its suffix
DEFAULT_PATTERN = r"(?P<test>[^.].*?)(\.[^.]*)?"


def compile_pattern(pattern: str | None, where: str) -> re.Pattern[str]:
    """Compile ``pattern`` (default :data:`DEFAULT_PATTERN`), refusing unknown groups."""
    if pattern is not None:  # before compiling: nested repeats backtrack exponentially
        safe_pattern(pattern, where, LoopFormatError)
    try:
        regex = re.compile(pattern if pattern is not None else DEFAULT_PATTERN)
    except (re.error, OverflowError, RecursionError) as exc:  # e.g. a{1,99999999999}
        raise LoopFormatError(f"{where}: pattern {pattern!r} is not a regular expression "
                              f"({exc})") from None
    unknown = set(regex.groupindex) - set(NAME_GROUPS)
    if unknown:
        raise LoopFormatError(f"{where}: pattern has unknown group(s) {', '.join(sorted(unknown))}"
                              f" (expected {', '.join(NAME_GROUPS)})")
    return regex


def number(text: str, decimal_mark: str, where: str, group: str) -> float:
    """A captured number with ``decimal_mark`` standing for the decimal point."""
    value = text.replace(decimal_mark, ".") if decimal_mark and decimal_mark != "." else text
    try:
        return float(value)
    except ValueError:
        raise LoopFormatError(f"{where}: file name group {group!r} = {text!r} is not a number "
                              f"(decimal mark {decimal_mark!r})") from None


def name_conditions(regex: re.Pattern[str], name: str, decimal_mark: str, where: str,
                    factors: dict[str, float]) -> dict[str, float | str]:
    """Conditions captured from a file name, numbers converted to SI with ``factors``.

    Returns ``{}`` entries only for groups that matched; ``test`` stays a string.
    """
    m = regex.fullmatch(name)
    if m is None:
        raise LoopFormatError(f"{where}: the file name does not match pattern {regex.pattern!r}")
    out: dict[str, float | str] = {}
    for group, text in m.groupdict().items():
        if text is None:
            continue
        if group == "test":
            out["test"] = text
        else:
            out[group] = number(text, decimal_mark, where, group) * factors.get(group, 1.0)
    return out
