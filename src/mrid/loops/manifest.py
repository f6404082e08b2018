"""A manifest: one row per loop file, with what the files themselves do not say.

Labs keep the conditions of a series in a spreadsheet.  A manifest is a CSV file
(separator detected) or a spreadsheet (``.xlsx`` through openpyxl, ``.ods`` through
odfpy: ``pip install mrid[spreadsheet]``) with a header row and one row per file:

``file`` (required)
    The loop file (CSV, HDF5, MATLAB) or folder, relative to the manifest's folder.
the command, its unit in the header
    ``current[A]``, ``current[mA]``, ``voltage[V]`` (also ``command[V]``, ``Y[V]``):
    the record's coil current or command voltage, as ``--current`` would give it.
``test``, ``frequency[Hz]``, ``amplitude[mm]`` (optional)
    Test id (default: the file name without its suffix), excitation frequency and
    displacement amplitude (unit in the header; SI without one).
any per-file loop option
    ``units``, ``columns``, ``rename`` (``old=new`` items separated by ``;``),
    ``kind``, ``sep``, ``decimal``, ``current_tolerance``, ``flip``, ``pattern``,
    ``decimal_mark``: the option for that file only (an empty cell: the command
    line's).

Other columns (notes, dates) are left out and listed with ``-v``.  A file's records
get the row's conditions; the files' record sets are then joined as several LOOPS are.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import LoopFormatError
from ..limits import MAX_TABLE_BYTES, regular_file
from ..units import command_unit_of, normalise_unit
from ._columns import VOLTAGE_NAMES, canonical_field, normalise_name, si_factor
from .headers import split_unit
from .record import RecordSet

log = logging.getLogger("mrid")

#: per-file loop options a manifest column may give (names as the CLI's, - or _)
ROW_OPTIONS = ("units", "columns", "rename", "kind", "sep", "decimal", "current_tolerance", "flip",
               "pattern", "decimal_mark")
#: spreadsheet suffix -> (pandas engine, package to install)
SPREADSHEETS = {".xlsx": ("openpyxl", "openpyxl"), ".xlsm": ("openpyxl", "openpyxl"),
                ".ods": ("odf", "odfpy")}


@dataclass(frozen=True)
class ManifestRow:
    """One file of a manifest: its path, read options, and the conditions of its records.

    ``conditions`` holds ``frequency`` [Hz] and ``amplitude`` [SI of the displacement,
    set once the file's kind is known] as given by the row.
    """

    file: Path
    line: int
    options: dict[str, Any] = field(default_factory=dict)
    frequency: float | None = None
    amplitude: tuple[float, str | None] | None = None


def _frame(path: Path, where: str):
    """The manifest's cells as text (pandas), every cell a str or None."""
    import pandas as pd

    suffix = path.suffix.lower()
    try:
        if suffix in SPREADSHEETS:
            engine, package = SPREADSHEETS[suffix]
            try:
                __import__(engine)
            except ImportError:
                raise LoopFormatError(f"{where}: reading {suffix} needs {package} "
                                      f"(pip install mrid[spreadsheet], or save the sheet as CSV)") from None
            df = pd.read_excel(path, engine=engine, dtype=str, sheet_name=0)
        else:
            with open(path, encoding="utf-8-sig", errors="replace") as fh:
                head = fh.readline()
            # the sniffer guesses a letter as the separator of a one-column manifest ("file"):
            # a header without any usual separator is one column
            sep = None if any(c in head for c in ",;\t|") else ","
            df = pd.read_csv(path, sep=sep, engine="python", dtype=str, encoding="utf-8-sig",
                             skip_blank_lines=True)
    except LoopFormatError:
        raise
    except Exception as exc:  # noqa: BLE001  (ParserError, UnicodeDecodeError, zip/xml errors ...)
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LoopFormatError(f"{where}: not a readable manifest ({msg})") from None
    return df.astype(object).where(df.notna(), None)


def _column_roles(headers: list[str], where: str) -> dict[str, tuple[str, str | None]]:
    """header -> (role, unit): ``file``, ``current`` (the command), ``test``, ``frequency``,
    ``amplitude`` or a loop option; other headers are left out (logged)."""
    roles: dict[str, tuple[str, str | None]] = {}
    seen: dict[str, str] = {}
    left = []
    for head in headers:
        name, unit = split_unit(str(head))
        key = normalise_name(name)
        if key in ("file", "path", "filename", "file_name"):
            role = "file"
        elif key in ROW_OPTIONS:
            role = key
        else:
            role = canonical_field(name) or ""
            if role == "current" and unit is None and key in VOLTAGE_NAMES:
                unit = "V"
            if role not in ("current", "test", "frequency", "amplitude"):
                left.append(str(head))
                continue
        if role in seen:
            what = "the command (a current or a voltage): give one" if role == "current" else role
            raise LoopFormatError(f"{where}: columns {seen[role]!r} and {head!r} both give {what}")
        seen[role] = str(head)
        roles[str(head)] = (role, unit)
    if "file" not in seen:
        raise LoopFormatError(f"{where}: no 'file' column (found {', '.join(map(str, headers))}); a manifest "
                              "has one row per file: file, current[A] or voltage[V], ...")
    if left:
        log.info("%s: left out column(s) %s", where, ", ".join(left))
    return roles


def _number(text: str, where: str) -> float:
    try:
        value = float(text.replace(",", ".")) if text.count(",") == 1 and "." not in text else float(text)
    except ValueError:
        raise LoopFormatError(f"{where}: {text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise LoopFormatError(f"{where}: {text!r} is not finite")
    return value


def _row(cells: Mapping[str, Any], roles: Mapping[str, tuple[str, str | None]], base: Path, line: int,
         where: str) -> ManifestRow:
    options: dict[str, Any] = {}
    frequency = amplitude = None
    file = None
    for head, (role, unit) in roles.items():
        text = cells.get(head)
        text = None if text is None else str(text).strip()
        if not text:
            continue
        cell = f"{where}, line {line}, column {head!r}"
        if role == "file":
            file = Path(text) if Path(text).is_absolute() else base / text
        elif role == "current":
            value = _number(text, cell)
            options["current"] = value * si_factor("current", unit, "linear", cell)
            options["command_unit"] = command_unit_of(unit)
        elif role == "test":
            options["test"] = text
        elif role == "frequency":
            frequency = _number(text, cell) * si_factor("frequency", unit, "linear", cell)
        elif role == "amplitude":
            amplitude = (_number(text, cell), unit)
        elif role == "current_tolerance":
            options[role] = _number(text, cell)
        elif role == "rename":
            options[role] = [item for item in text.split(";") if item.strip()]
        else:
            options[role] = text
    if file is None:
        raise LoopFormatError(f"{where}, line {line}: no file given")
    return ManifestRow(file, line, options, frequency, amplitude)


def read_manifest(path: str | os.PathLike[str]) -> list[ManifestRow]:
    """The rows of a manifest (CSV, ``.xlsx`` or ``.ods``), files resolved against its folder.

    Raises
    ------
    LoopFormatError
        An unreadable file, no ``file`` column, two columns of one role, a cell that
        is not a number where one is needed, a unit that does not fit, no rows.
    """
    path = Path(path)
    where = str(path)
    regular_file(path, LoopFormatError, MAX_TABLE_BYTES)  # before any open: a FIFO never blocks
    df = _frame(path, where)
    roles = _column_roles([str(c) for c in df.columns], where)
    base = path.parent
    first = 2  # header on line 1
    rows = [_row(dict(zip(map(str, df.columns), values, strict=True)), roles, base, first + k, where)
            for k, values in enumerate(df.itertuples(index=False, name=None))
            if any(v is not None and str(v).strip() for v in values)]
    if not rows:
        raise LoopFormatError(f"{where}: the manifest lists no file")
    return rows


def _merged_units(given: Any, command_unit: str) -> Any:
    """The units option with ``current=V`` added for a row that gives a voltage."""
    if command_unit != "V":
        return given
    if given is None:
        return {"current": "V"}
    if isinstance(given, str):
        return f"{given},current=V"
    return {**dict(given), "current": "V"}


def read_manifest_loops(path: str | os.PathLike[str],
                        read_one: Callable[[Path, dict[str, Any]], RecordSet],
                        combine: Callable[[list[RecordSet]], RecordSet],
                        format_of: Callable[[Path], str], **options: Any) -> RecordSet:
    """Records of every file of a manifest: ``read_one(file, options)`` per row, joined by ``combine``.

    ``options`` are the command line's loop options; a row's options replace them for
    its file, its command becomes the file's ``current`` (and ``current=V`` in its units
    for a voltage), its frequency and amplitude the file's records'.  ``format_of`` names a
    file's format (:func:`mrid.loops.io.loop_format`, handed in: io imports this module).
    """
    where = str(path)
    sets = []
    for row in read_manifest(path):
        opts = {**options, **row.options}
        command_unit = opts.pop("command_unit", "A")
        if "current" in row.options:
            opts["units"] = _merged_units(opts.get("units"), command_unit)
        if not row.file.exists():
            raise LoopFormatError(f"{where}, line {row.line}: {row.file}: no such file or directory")
        if "test" not in opts and format_of(row.file) in ("csv", "mat"):
            opts["test"] = row.file.stem
        try:
            records = read_one(row.file, opts)
        except LoopFormatError as exc:
            raise LoopFormatError(f"{where}, line {row.line}: {exc}") from None
        sets.append(_with_conditions(records, row, f"{where}, line {row.line}"))
    return sets[0] if len(sets) == 1 else combine(sets)


def _with_conditions(records: RecordSet, row: ManifestRow, where: str) -> RecordSet:
    if row.frequency is None and row.amplitude is None:
        return records
    changes: dict[str, Any] = {}
    if row.frequency is not None:
        changes["frequency"] = row.frequency
    if row.amplitude is not None:
        value, unit = row.amplitude
        changes["amplitude"] = value * si_factor("amplitude", unit and normalise_unit(unit), records.kind,
                                                 f"{where}, column amplitude")
    return RecordSet([r.with_(**changes) for r in records], records.metadata)
