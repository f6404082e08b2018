"""Long-format CSV loop files: one row per sample.

Columns (any order; names through :data:`mrid.loops._columns.ALIASES`, so ``t``,
``I``, ``angle``, ``position`` ... are accepted):

- required: ``time``, ``current``, ``displacement``, and ``torque`` (rotary) or
  ``force`` (linear);
- optional: ``velocity``, ``test``, ``frequency``, ``amplitude``.

A unit in brackets overrides the SI default: ``displacement[deg]``, ``force[kN]``,
``torque[N*mm]``, ``velocity[mm/s]``.  A record is one (current, test) group of
rows; without a ``test`` column the rows are split by current.  Files are parsed
with pandas' pyarrow engine (multi-threaded), so 10 million rows load in seconds.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._atomic import atomic_path
from ..exceptions import LoopFormatError, UnitError
from ..limits import MAX_HEADER_BYTES
from ..units import split_header
from ._columns import LOAD_FIELD_KIND, canonical_field, parse_units_option, si_factor
from .record import UNITS, LoopRecord, RecordSet

_NUMERIC = ("time", "current", "displacement", "torque", "force", "velocity",
            "frequency", "amplitude")


def _read_header(path: Path) -> list[str]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            first = fh.readline(MAX_HEADER_BYTES + 1)
    except UnicodeDecodeError:
        raise LoopFormatError(f"{path}: not a text (UTF-8) CSV file") from None
    if not first.strip():
        raise LoopFormatError(f"{path}: empty file (no header line)")
    if len(first) > MAX_HEADER_BYTES:
        raise LoopFormatError(f"{path}: the header line is longer than {MAX_HEADER_BYTES} characters "
                              "(not a CSV loop file?)")
    if first.startswith("# format:") and "mrid-parameter-table" in first:
        raise LoopFormatError(f"{path}: is a parameter table, not loops")
    if first.lstrip().startswith(("{", "[")):
        raise LoopFormatError(f"{path}: looks like JSON; loops are read from CSV, HDF5 or a folder")
    headers = next(csv.reader([first]))
    if len(headers) == 1:
        sep = next((c for c in ";\t|" if c in first), None)
        if sep is not None:
            raise LoopFormatError(f"{path}: the header has no commas but {sep!r}: mrid reads comma-separated CSV "
                                  "(for whitespace-separated rig files use a folder with --columns)")
    return headers


def map_columns(headers: Sequence[str], where: str) -> dict[str, tuple[str, str | None]]:
    """Map raw headers to ``{field: (raw header, unit or None)}``, rejecting unknown ones."""
    out: dict[str, tuple[str, str | None]] = {}
    for raw in headers:
        try:
            name, unit = split_header(raw)
        except UnitError as exc:
            raise LoopFormatError(f"{where}: {exc}") from None
        field = canonical_field(name)
        if field is None or field == "load":
            raise LoopFormatError(
                f"{where}: unknown column {raw!r} (expected time, current, displacement, "
                "torque or force, and optionally velocity, test, frequency, amplitude)")
        if field in out:
            raise LoopFormatError(
                f"{where}: columns {out[field][0]!r} and {raw!r} both give {field}")
        out[field] = (raw, unit)
    return out


def _kind_of(fields: Mapping[str, Any], kind: str | None, where: str) -> str:
    loads = [f for f in LOAD_FIELD_KIND if f in fields]
    if len(loads) == 2:
        raise LoopFormatError(f"{where}: has both a torque and a force column; give one")
    if not loads:
        raise LoopFormatError(f"{where}: missing column torque or force")
    found = LOAD_FIELD_KIND[loads[0]]
    if kind is not None and kind != found:
        raise LoopFormatError(f"{where}: kind {kind!r} asked for, but the file has a "
                              f"{loads[0]} column ({found})")
    return found


def numeric_column(values: pd.Series, where: str, column: str, line_offset: int) -> np.ndarray:
    """A float64 array of a column; a non-numeric or non-finite cell raises with its line.

    ``line_offset`` is added to the 0-based row index to give the file line number.
    """
    if pd.api.types.is_numeric_dtype(values.dtype) and not pd.api.types.is_bool_dtype(values.dtype):
        arr = values.to_numpy(dtype=float, na_value=np.nan)
    else:
        coerced = pd.to_numeric(values, errors="coerce")
        bad = coerced.isna().to_numpy() & values.notna().to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise LoopFormatError(f"{where}: column {column!r}, line {i + line_offset}: "
                                  f"not a number ({values.iloc[i]!r})")
        arr = coerced.to_numpy(dtype=float, na_value=np.nan)
    finite = np.isfinite(arr)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        what = "missing or NaN value" if np.isnan(arr[i]) else f"infinite value ({float(arr[i])})"
        raise LoopFormatError(f"{where}: column {column!r}, line {i + line_offset}: {what}")
    return arr


def _groups(keys: list[np.ndarray]) -> tuple[np.ndarray, int]:
    """Group codes in order of first appearance for the combined keys."""
    if len(keys) == 1:
        codes, uniq = pd.factorize(keys[0])
        return codes, len(uniq)
    code = np.zeros(keys[0].shape[0], dtype=np.int64)
    for k in keys:
        c, uniq = pd.factorize(k)
        code = code * len(uniq) + c
    codes, uniq = pd.factorize(code)
    return codes, len(uniq)


def check_time(t: np.ndarray, rows: np.ndarray | slice, where: str, line_offset: int) -> None:
    """Raise naming the line when time is duplicated or decreasing."""
    dt = np.diff(t)
    bad = dt <= 0
    if bad.any():
        j = int(np.flatnonzero(bad)[0]) + 1
        row = (rows.start or 0) + j if isinstance(rows, slice) else int(rows[j])
        what = "duplicated" if dt[j - 1] == 0 else "decreasing (non-monotonic)"
        raise LoopFormatError(f"{where}: column 'time', line {row + line_offset}: time is "
                              f"{what} (t = {float(t[j])!r} s after {float(t[j - 1])!r} s)")


def _constant(values: np.ndarray, where: str, column: str) -> float:
    v0 = float(values[0])
    if np.any(np.abs(values - v0) > 1e-9 * max(abs(v0), 1e-300)):
        raise LoopFormatError(f"{where}: column {column!r} varies within one record")
    return v0


def read_csv(path: str | os.PathLike[str], *, kind: str | None = None,
             units: str | Mapping[str, str] | None = None) -> RecordSet:
    """Read a long-format CSV loop file.

    Parameters
    ----------
    path : path-like
        The CSV file.
    kind : {"rotary", "linear"}, optional
        Expected kind; by default taken from the load column (torque or force).
    units : str or mapping, optional
        Units of columns whose header has no ``[unit]``, e.g. ``"displacement=deg"``;
        bracketed units in the header take precedence.  Default: SI.

    Returns
    -------
    RecordSet
        One record per (current, test) group, SI units, in order of first appearance.

    Raises
    ------
    LoopFormatError
        Missing or empty file, unknown, duplicated or missing columns, a non-numeric,
        NaN or infinite cell (with its line), non-monotonic or duplicated time, mixed
        units.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise LoopFormatError(f"{where}: no such file")
    if path.stat().st_size == 0:
        raise LoopFormatError(f"{where}: empty file")
    columns = map_columns(_read_header(path), where)
    missing = [f for f in ("time", "current", "displacement") if f not in columns]
    if missing:
        raise LoopFormatError(f"{where}: missing column {', '.join(missing)}")
    kind = _kind_of(columns, kind, where)
    load_field = "torque" if kind == "rotary" else "force"
    default_units = parse_units_option(units, where)
    factors = {}
    units_found = {}
    for field, (raw, unit) in columns.items():
        if field == "test":
            continue
        if unit is not None and field in default_units and default_units[field] != unit:
            raise LoopFormatError(f"{where}: column {raw!r} gives its unit, and the units option "
                                  f"says {field}={default_units[field]}; give one")
        unit = unit if unit is not None else default_units.get(field)
        factors[field] = si_factor(field, unit, kind, f"{where}: column {raw!r}")
        units_found[field] = unit if unit is not None else UNITS[kind].get(
            "load" if field == load_field else field)
    dtype = {columns["test"][0]: str} if "test" in columns else None
    try:
        df = pd.read_csv(path, engine="pyarrow", dtype=dtype, encoding="utf-8")
    except Exception as exc:  # pyarrow.ArrowInvalid, pandas ParserError, UnicodeDecodeError
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LoopFormatError(f"{where}: cannot parse as CSV: {msg}") from None
    if len(df) == 0:
        raise LoopFormatError(f"{where}: no data rows below the header")
    absent = [raw for raw, _ in columns.values() if raw not in df.columns]
    if absent:
        raise LoopFormatError(f"{where}: the CSV parser did not find column(s) "
                              f"{', '.join(map(repr, absent))} of the header line")
    line0 = 2  # header is line 1
    data: dict[str, np.ndarray] = {}
    for field in _NUMERIC:
        if field in columns:
            raw = columns[field][0]
            arr = numeric_column(df[raw], where, raw, line0)
            if factors[field] != 1.0:
                arr = arr * factors[field]
            data[field] = arr
    tests = None
    if "test" in columns:
        raw = columns["test"][0]
        col = df[raw]
        if col.isna().any():
            i = int(np.flatnonzero(col.isna().to_numpy())[0])
            raise LoopFormatError(f"{where}: column {raw!r}, line {i + line0}: missing test id")
        tests = col.to_numpy(dtype=object)
    del df
    keys = [data["current"]] + ([tests] if tests is not None else [])
    codes, n_groups = _groups(keys)
    contiguous = np.count_nonzero(np.diff(codes)) + 1 == n_groups
    if contiguous:
        edges = np.concatenate(([0], np.flatnonzero(np.diff(codes)) + 1, [codes.shape[0]]))
        selections: list[np.ndarray | slice] = [slice(int(a), int(b))
                                                for a, b in zip(edges[:-1], edges[1:], strict=True)]
    else:
        order = np.argsort(codes, kind="stable")
        counts = np.bincount(codes, minlength=n_groups)
        selections = np.split(order, np.cumsum(counts)[:-1])
    # test ids: the test column, made unique by the current when one test spans several
    first_rows = [sel.start if isinstance(sel, slice) else int(sel[0]) for sel in selections]
    currents = [float(data["current"][r]) for r in first_rows]
    if tests is not None:
        names = [str(tests[r]) for r in first_rows]
        dup = {n for n in names if names.count(n) > 1}
        names = [f"{n}@{c:g}A" if n in dup else n for n, c in zip(names, currents, strict=True)]
    else:
        names = [f"{c:g}A" for c in currents]
    records = []
    for sel, name, cur in zip(selections, names, currents, strict=True):
        rwhere = f"{where} (record {name!r})"
        t = data["time"][sel]
        check_time(t, sel, rwhere, line0)
        fields: dict[str, Any] = {}
        for opt in ("frequency", "amplitude"):
            if opt in data:
                fields[opt] = _constant(data[opt][sel], rwhere, columns[opt][0])
        records.append(LoopRecord(
            time=t, displacement=data["displacement"][sel], load=data[load_field][sel],
            current=cur, kind=kind,  # type: ignore[arg-type]
            velocity=data["velocity"][sel] if "velocity" in data else None,
            test=name, metadata={"source": rwhere, "file": where, "units": dict(units_found)},
            **fields))
    return RecordSet(records, metadata={"source": where, "format": "csv",
                                        "units": dict(units_found)})


def write_csv(records: RecordSet | Sequence[LoopRecord], path: str | os.PathLike[str]) -> None:
    """Write records as a long-format CSV in SI, units in the header, atomically.

    Floats are written with Python's shortest round-trip representation, so reading
    the file back with :func:`read_csv` gives the same numbers bit for bit.
    ``velocity``, ``frequency`` and ``amplitude`` columns are written when every
    record has them.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Records of one kind.
    path : path-like
        Output file; replaced only once it is completely written.
    """
    records = records if isinstance(records, RecordSet) else RecordSet(records)
    kind = records.kind
    u = UNITS[kind]
    load = "torque" if kind == "rotary" else "force"
    has_v = all(r.velocity is not None for r in records)
    has_f = all(r.frequency is not None for r in records)
    has_a = all(r.amplitude is not None for r in records)
    parts = []
    for r in records:
        cols: dict[str, Any] = {
            "test": np.full(r.n_samples, r.test, dtype=object),
            "current[A]": np.full(r.n_samples, r.current),
            "time[s]": r.time,
            f"displacement[{u['displacement']}]": r.displacement,
            f"{load}[{u['load']}]": r.load,
        }
        if has_v:
            cols[f"velocity[{u['velocity']}]"] = r.velocity
        if has_f:
            cols["frequency[Hz]"] = np.full(r.n_samples, r.frequency)
        if has_a:
            cols[f"amplitude[{u['amplitude']}]"] = np.full(r.n_samples, r.amplitude)
        parts.append(pd.DataFrame(cols))
    df = pd.concat(parts, ignore_index=True)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, lineterminator="\n")
