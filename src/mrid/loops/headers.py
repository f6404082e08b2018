"""Column headers as lab software writes them: a name and a unit in one of three styles.

``time[s]`` (brackets), ``Time (s)`` (parentheses) and ``time_s`` (a unit after the
last ``_``: ``current_mA``, ``torque_Nm``, ``velocity_mm_s`` for mm/s).  Names are
matched case-insensitively through :data:`mrid.loops._columns.ALIASES` (``T`` for
torque, ``F`` for force and ``M`` for moment are read case-sensitively, as ``t`` is
time).  Columns mrid does not know, and an unnamed index column, are ignored.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from ..exceptions import LoopFormatError, UnitError
from ..units import dimension_of
from ._columns import canonical_field

#: the three unit styles of a header, for messages
UNIT_STYLES = "name[unit] (time[s]), name (unit) (Time (s)) or name_unit (time_s)"
#: what a loop header must give, for messages
EXPECTED = ("time, current, displacement (or angle, theta, position, x, stroke) and torque "
            "(T, moment) or force (F, load); optionally velocity, test, frequency, amplitude")

_BRACKETS = re.compile(r"^(.*?)\s*\[\s*([^\[\]]*?)\s*\]$")
_PARENS = re.compile(r"^(.*?)\s*\(\s*([^()]*?)\s*\)$")
_INDEX = re.compile(r"(unnamed:?\s*\d*(_level_\d+)?|index|)", re.IGNORECASE)


@dataclass(frozen=True)
class Column:
    """One column of a loop file: its position, header text, field and unit.

    ``field`` is None for a column that is ignored (unknown name or index column).
    """

    position: int
    raw: str
    field: str | None
    unit: str | None

    def label(self) -> str:
        """``'Angle (deg)' (column 3)`` for messages (1-based column number)."""
        return f"{self.raw!r} (column {self.position + 1})"


def _is_unit(text: str) -> bool:
    try:
        dimension_of(text)
    except UnitError:
        return False
    return True


def split_unit(header: str) -> tuple[str, str | None]:
    """Split a header into name and unit: ``x[mm]``, ``x (mm)``; no unit -> None.

    Empty brackets (``time[]``) give the unit ``""``: not SI by default, an error for
    a column mrid reads (:func:`map_header`).
    """
    text = str(header).strip()
    for style in (_BRACKETS, _PARENS):
        m = style.match(text)
        if m is not None and m.group(1).strip():
            return m.group(1).strip(), m.group(2)
    return text, None


def _suffix_unit(name: str) -> tuple[str | None, str | None]:
    """``current_mA`` -> ("current", "mA"); ``velocity_mm_s`` -> ("velocity", "mm/s")."""
    parts = [p for p in re.split(r"[_\s]+", name) if p]
    for k in (2, 1):
        if len(parts) > k:
            base, unit = "_".join(parts[:-k]), "/".join(parts[-k:])
            field = canonical_field(base)
            if field is not None and _is_unit(unit):
                return field, unit
    return None, None


def parse_header(header: str, position: int) -> Column:
    """Field and unit of one header cell (field None: the column is ignored)."""
    raw = str(header).strip()
    if _INDEX.fullmatch(raw):
        return Column(position, raw, None, None)
    name, unit = split_unit(raw)
    field = canonical_field(name)
    if field is None and unit is None:
        field, unit = _suffix_unit(name)
    if field == "load":  # "load": torque or force by its unit
        field = "torque" if unit is not None and _is_unit(unit) and dimension_of(unit) == "torque" \
            else "force"
    return Column(position, raw, field, unit)


def map_header(headers: Sequence[str], where: str) -> list[Column]:
    """Columns of a header line; two columns giving one field is an error naming both."""
    columns = _voltage_beside_current([parse_header(h, i) for i, h in enumerate(headers)])
    seen: dict[str, Column] = {}
    for c in columns:
        if c.field is None:
            continue
        if c.unit == "":
            raise LoopFormatError(f"{where}: column {c.label()} has an empty unit; write it "
                                  f"({c.field}[unit]) or leave the brackets out for SI")
        if c.field in seen:
            raise LoopFormatError(
                f"{where}: ambiguous header: {seen[c.field].label()} and {c.label()} both map to "
                f"{c.field}; skip one with --columns (e.g. 'skip') or rename one with --rename")
        seen[c.field] = c
    return columns


def is_voltage(column: Column) -> bool:
    """A column of the current field that holds a voltage: a V unit, or named voltage without a unit."""
    from ..units import command_unit_of
    from ._columns import VOLTAGE_NAMES, normalise_name

    if column.unit is not None:
        return _is_unit(column.unit) and command_unit_of(column.unit) == "V"
    return normalise_name(split_unit(column.raw)[0]) in VOLTAGE_NAMES


def _voltage_beside_current(columns: list[Column]) -> list[Column]:
    """A coil voltage logged beside the coil current is an extra channel: the current is the command."""
    command = [c for c in columns if c.field == "current"]
    currents = [c for c in command if not is_voltage(c)]
    if len(command) < 2 or len(currents) != 1:
        return columns
    return [Column(c.position, c.raw, None, c.unit) if c.field == "current" and is_voltage(c) else c
            for c in columns]


def missing_fields_error(where: str, line: int, columns: Sequence[Column],
                         missing: Sequence[str]) -> LoopFormatError:
    """The error for a header that lacks required fields: what was found, what is accepted."""
    found = ", ".join(f"{c.raw!r} -> {c.field or 'ignored'}" for c in columns) or "nothing"
    return LoopFormatError(
        f"{where}: line {line}: cannot map the header to loop columns: missing column "
        f"{', '.join(missing)}; found {found}; expected {EXPECTED}, with units written as "
        f"{UNIT_STYLES} (or map columns with --columns / --rename)")
