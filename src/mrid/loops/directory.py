"""Importer for folders of headerless, whitespace-separated files named after the test.

Real rigs write one file per test and encode the conditions in its name, e.g.
``25mm0x25Hz0x75A.txt`` (25 mm, 0.25 Hz, 0.75 A, with ``x`` for the decimal point).
Nothing here is specific to one dataset; four options describe a folder:

``pattern``
    A regular expression matched against the whole file name, with named groups
    among ``current``, ``amplitude``, ``frequency`` and ``test``.  Files that do not
    match (README, LICENSE, ...) are skipped.  Without a ``test`` group the test id
    is the file name without its suffix.
``decimal_mark``
    The character(s) standing for the decimal point in the captured numbers; each
    occurrence is replaced by ``.`` before conversion (``"x"``: ``0x25`` -> 0.25).
``columns``
    The file's columns in order, as names of the CSV reader (``time``, ``displacement``,
    ``velocity``, ``torque`` or ``force``, ``current`` ...); ``skip`` or ``_`` ignores
    a column.
``units``
    Units of the columns, ``"displacement=mm,velocity=mm/s,force=N"``; SI when not
    given.  A captured ``amplitude`` is in the displacement's unit unless
    ``amplitude=...`` says otherwise; a captured ``current`` is in A unless
    ``current=mA``; a captured ``frequency`` in Hz.

The real UTFSM MR damper tests load with::

    read_loops("data/mr-damper-utfsm",
               pattern=r"(?P<amplitude>[0-9x]+)mm(?P<frequency>[0-9x]+)Hz(?P<current>[0-9x]+)A\\.txt",
               decimal_mark="x", columns="time,displacement,velocity,force",
               units="displacement=mm,velocity=mm/s,force=N")
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..exceptions import LoopFormatError
from ..limits import max_line_bytes, safe_pattern
from ._columns import LOAD_FIELD_KIND, canonical_field, parse_units_option, si_factor
from .csv_io import check_time, numeric_column
from .record import UNITS, LoopRecord, RecordSet

_NAME_GROUPS = ("current", "amplitude", "frequency", "test")
DEFAULT_PATTERN = r"(?P<test>[^.].*?)(\.[^.]*)?"


def parse_columns(columns: str | Sequence[str], where: str) -> list[str | None]:
    """Parse ``"time,displacement,velocity,force"`` into canonical fields (None = skip)."""
    items = columns.split(",") if isinstance(columns, str) else list(columns)
    out: list[str | None] = []
    for raw in items:
        raw = raw.strip()
        if raw.lower() in ("skip", "_", "-"):
            out.append(None)
            continue
        field = canonical_field(raw)
        if field is None or field == "load":
            raise LoopFormatError(f"{where}: columns option: unknown column {raw!r}")
        if field in out:
            raise LoopFormatError(f"{where}: columns option gives {field} twice")
        out.append(field)
    return out


def _number(text: str, decimal_mark: str, where: str, group: str) -> float:
    value = text.replace(decimal_mark, ".") if decimal_mark and decimal_mark != "." else text
    try:
        return float(value)
    except ValueError:
        raise LoopFormatError(f"{where}: file name group {group!r} = {text!r} is not a number "
                              f"(decimal mark {decimal_mark!r})") from None


def read_directory(path: str | os.PathLike[str], *, pattern: str | None = None,
                   columns: str | Sequence[str] | None = None,
                   units: str | Mapping[str, str] | None = None, kind: str | None = None,
                   decimal_mark: str = ".") -> RecordSet:
    """Read every file of a folder whose name matches ``pattern`` as one record.

    Parameters
    ----------
    path : path-like
        The folder.
    pattern : str, optional
        Regular expression matched against each whole file name, with named groups
        ``current`` [A], ``amplitude`` [displacement unit], ``frequency`` [Hz],
        ``test``.  Default: every file not starting with a dot, test id = stem.
    columns : str or sequence of str
        Column names in file order (required), e.g. ``"time,displacement,velocity,force"``.
    units : str or mapping, optional
        ``"displacement=mm,velocity=mm/s,force=N"``; SI for columns not named.
    kind : {"rotary", "linear"}, optional
        Expected kind; by default from the load column (torque or force).
    decimal_mark : str
        Stands for the decimal point in captured numbers (``"x"`` for ``0x25``).

    Returns
    -------
    RecordSet
        One record per matching file, sorted by file name, SI units.

    Raises
    ------
    LoopFormatError
        Not a folder, no file matching, bad options, a file with the wrong number of
        columns, a non-numeric or non-finite cell (file, column and line), time not
        increasing, no current for a file.
    """
    folder = Path(path)
    where = str(folder)
    if not folder.is_dir():
        raise LoopFormatError(f"{where}: no such directory")
    if columns is None:
        raise LoopFormatError(f"{where}: a directory needs the columns option "
                              "(e.g. 'time,displacement,velocity,force')")
    fields = parse_columns(columns, where)
    if "time" not in fields or "displacement" not in fields:
        raise LoopFormatError(f"{where}: columns option must name time and displacement")
    loads = [f for f in fields if f in LOAD_FIELD_KIND]
    if len(loads) != 1:
        raise LoopFormatError(f"{where}: columns option must name one of torque or force")
    found_kind = LOAD_FIELD_KIND[loads[0]]
    if kind is not None and kind != found_kind:
        raise LoopFormatError(f"{where}: kind {kind!r} asked for, but the columns give "
                              f"{loads[0]} ({found_kind})")
    kind = found_kind
    if "test" in fields:
        raise LoopFormatError(f"{where}: the test id comes from the file name, not a column")
    try:
        regex = re.compile(safe_pattern(pattern, where, LoopFormatError) if pattern is not None
                           else DEFAULT_PATTERN)
    except re.error as exc:
        raise LoopFormatError(f"{where}: pattern {pattern!r} is not a regular expression "
                              f"({exc})") from None
    unknown = set(regex.groupindex) - set(_NAME_GROUPS)
    if unknown:
        raise LoopFormatError(f"{where}: pattern has unknown group(s) {', '.join(sorted(unknown))}"
                              f" (expected {', '.join(_NAME_GROUPS)})")
    if "current" not in regex.groupindex and "current" not in fields:
        raise LoopFormatError(f"{where}: the current is unknown: give the pattern a "
                              "(?P<current>...) group or the files a current column")
    unit_of = parse_units_option(units, where)
    factors = {f: si_factor(f, unit_of.get(f), kind, f"{where}: units of {f}")
               for f in fields if f is not None}
    amp_factor = si_factor("amplitude", unit_of.get("amplitude", unit_of.get("displacement")),
                           kind, f"{where}: units of amplitude")
    cur_factor = si_factor("current", unit_of.get("current"), kind, f"{where}: units of current")
    freq_factor = si_factor("frequency", unit_of.get("frequency"), kind,
                            f"{where}: units of frequency")
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and not p.name.startswith(".") and regex.fullmatch(p.name))
    if not files:
        raise LoopFormatError(f"{where}: no file matches pattern {regex.pattern!r}")
    load_field = loads[0]
    units_si = UNITS[kind]
    records = []
    for file in files:
        fwhere = str(file)
        m = regex.fullmatch(file.name)
        assert m is not None
        groups = {k: v for k, v in m.groupdict().items() if v is not None}
        opt: dict[str, Any] = {}
        nominal: dict[str, float] = {}
        if "amplitude" in groups:
            opt["amplitude"] = _number(groups["amplitude"], decimal_mark, fwhere, "amplitude") \
                * amp_factor
            nominal["amplitude"] = opt["amplitude"]
        if "frequency" in groups:
            opt["frequency"] = _number(groups["frequency"], decimal_mark, fwhere, "frequency") \
                * freq_factor
            nominal["frequency"] = opt["frequency"]
        if file.stat().st_size == 0:
            raise LoopFormatError(f"{fwhere}: empty file")
        max_line_bytes(file, error=LoopFormatError)  # one 10 MB line makes pandas abort
        try:
            df = pd.read_csv(file, sep=r"\s+", header=None, engine="c", dtype=str,
                             comment="#", skip_blank_lines=True, keep_default_na=False)
        except pd.errors.EmptyDataError:
            raise LoopFormatError(f"{fwhere}: empty file") from None
        except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
            msg = str(exc).strip().splitlines()[0]
            raise LoopFormatError(f"{fwhere}: cannot parse: {msg}") from None
        if df.shape[1] != len(fields):
            raise LoopFormatError(f"{fwhere}: has {df.shape[1]} columns, the columns option "
                                  f"gives {len(fields)} ({','.join(f or 'skip' for f in fields)})")
        data: dict[str, np.ndarray] = {}
        for j, field in enumerate(fields):
            if field is None:
                continue
            arr = numeric_column(df[j].replace("", np.nan), fwhere, field, 1)
            if factors[field] != 1.0:
                arr = arr * factors[field]
            data[field] = arr
        t = data["time"]
        check_time(t, slice(0, t.shape[0]), fwhere, 1)
        if "current" in data:
            cur = float(data["current"][0])
            if np.any(data["current"] != cur):
                raise LoopFormatError(f"{fwhere}: column 'current' varies within the file")
            if "current" in groups:
                raise LoopFormatError(f"{fwhere}: current given both by the name and a column")
        else:
            cur = _number(groups["current"], decimal_mark, fwhere, "current") * cur_factor
        test = groups.get("test") or file.stem
        records.append(LoopRecord(
            time=t, displacement=data["displacement"], load=data[load_field],
            velocity=data.get("velocity"), current=cur, kind=kind,  # type: ignore[arg-type]
            test=test, metadata={"source": fwhere, "file": fwhere, "nominal": nominal,
                                 "units": {f: unit_of.get(f, units_si.get(
                                     "load" if f == load_field else f))
                                     for f in fields if f is not None}},
            **opt))
    return RecordSet(records, metadata={
        "source": where, "format": "directory",
        "options": {"pattern": regex.pattern, "columns": ",".join(f or "skip" for f in fields),
                    "units": unit_of, "decimal_mark": decimal_mark, "kind": kind}})
