"""Long-format delimited loop files (CSV, TSV, spreadsheet exports): one row per sample.

Columns (any order; names through :data:`mrid.loops._columns.ALIASES`, so ``t``,
``I``, ``angle``, ``position``, ``T`` ... are accepted; other columns are ignored):

- required: ``time``, ``current`` (or ``current=`` / a file-name pattern),
  ``displacement``, and ``torque`` (rotary) or ``force`` (linear);
- optional: ``velocity``, ``test``, ``frequency``, ``amplitude``.

A unit overrides the SI default in one of three styles (:mod:`mrid.loops.headers`):
``displacement[deg]``, ``Displacement (deg)``, ``displacement_deg``.  Separator,
decimal mark, header line and comments are detected (:mod:`mrid.loops.dialect`).
Records are the ``test`` groups of rows, each cut at its current setpoints
(:mod:`mrid.loops.setpoints`), so a measured (noisy) current gives one record per
setpoint.  Files are parsed by pandas, with its pyarrow engine (multi-threaded)
whenever the layout allows, so 10 million rows load in seconds; a small plain file
(header, one-character separator, decimal point, no comments) is read by
``numpy.loadtxt`` instead, since importing pandas would cost more than the whole read
(issue 12), and any file that path cannot read goes to pandas, which says what is wrong.
"""

from __future__ import annotations

import logging
import os
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._atomic import atomic_path
from ..exceptions import LoopFormatError
from ..limits import MAX_HEADER_BYTES, header_line_within, max_line_bytes, regular_file
from ..units import command_unit_of
from ._columns import VOLTAGE_NAMES, normalise_name, parse_units_option, si_factor
from .dialect import WHITESPACE, Dialect, detect_dialect, read_sample
from .filenames import compile_pattern, name_conditions
from .headers import Column, split_unit
from .layout import file_layout, kind_of, parse_rename, require_fields, used_columns
from .record import UNITS, LoopRecord, RecordSet
from .setpoints import command_varies, default_tolerance, group_setpoints, switching

#: how a test's command is read: "auto" (setpoints unless it varies), "setpoints", "varying"
COMMAND_MODES = ("auto", "setpoints", "varying")

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("mrid")

#: plain files up to this size are parsed by numpy.loadtxt, bigger ones by pandas
SMALL_FILE_BYTES = 16 * 2**20

_EXTRA_FIELDS = re.compile(r"Expected \d+ fields in line (\d+), saw (\d+)")

_NUMERIC = ("time", "current", "displacement", "torque", "force", "velocity",
            "frequency", "amplitude")


def open_sample(path: Path, where: str) -> list[str]:
    """The first lines of a loop text file: the one place a loop text file is first opened."""
    regular_file(path, LoopFormatError)  # before any open: a FIFO or /dev/zero never blocks
    header_line_within(path, where, MAX_HEADER_BYTES, LoopFormatError)  # csv stops at 128 KiB
    lines = read_sample(path, where)
    first = next((ln for ln in lines if ln.strip()), "")
    if (first.startswith("# format:") and "mrid-parameter-table" in first) or _table_sidecar(path):
        raise LoopFormatError(f"{where}: is a parameter table, not loops")
    if first.lstrip().startswith(("{", "[")):
        raise LoopFormatError(f"{where}: looks like JSON; loops are read from CSV, HDF5 or a folder")
    return lines


def _table_sidecar(path: Path) -> bool:
    """True when a parameter table's header (``p.csv.json``) sits beside the file."""
    side = path.with_name(path.name + ".json")
    if not side.is_file():
        return False
    with open(side, "rb") as fh:
        return b'"mrid-parameter-table"' in fh.read(4096)


def numeric_column(values: pd.Series | np.ndarray, where: str, column: str, line_offset: int,
                   decimal: str = ".") -> np.ndarray:
    """A float64 array of a column; a non-numeric or non-finite cell raises with its line.

    ``line_offset`` is added to the 0-based row index to give the file line number.
    """
    if isinstance(values, np.ndarray):  # parsed as float by numpy.loadtxt
        arr = values
    elif _is_number_dtype(values.dtype):
        arr = values.to_numpy(dtype=float, na_value=np.nan)
    else:
        import pandas as pd

        text = values.str.replace(",", ".", regex=False) if decimal == "," else values
        coerced = pd.to_numeric(text, errors="coerce")
        bad = coerced.isna().to_numpy() & values.notna().to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise LoopFormatError(f"{where}: column {column!r}, line {i + line_offset}: "
                                  f"not a number ({values.iloc[i]!r}; decimal mark {decimal!r})")
        arr = coerced.to_numpy(dtype=float, na_value=np.nan)
    finite = np.isfinite(arr)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        what = "missing or NaN value" if np.isnan(arr[i]) else f"infinite value ({float(arr[i])})"
        raise LoopFormatError(f"{where}: column {column!r}, line {i + line_offset}: {what}")
    return arr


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


def _is_number_dtype(dtype: Any) -> bool:
    import pandas as pd

    return pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype)


def _read_small(path: Path, dialect: Dialect, used: list[Column]) -> dict[int, np.ndarray] | None:
    """The used columns of a small plain file by ``numpy.loadtxt``; None when pandas must read it.

    Plain: a header, a one-character separator, a decimal point, no comment lines.
    Any cell loadtxt cannot take (empty, quoted oddly, a ragged row) sends the file
    to pandas, whose messages name the line; the values are the same either way
    (both parse decimals correctly rounded; tests compare the two on every layout).
    """
    if not (dialect.has_header and dialect.sep != WHITESPACE and dialect.decimal == "."
            and not dialect.comments and path.stat().st_size <= SMALL_FILE_BYTES):
        return None
    options = {"delimiter": dialect.sep, "skiprows": dialect.header_line + 1, "ndmin": 2,
               "comments": None, "quotechar": '"', "encoding": "utf-8-sig"}
    numeric = [c.position for c in used if c.field != "test"]
    text = [c.position for c in used if c.field == "test"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "input contained no data" and the like
            values = np.loadtxt(path, dtype=float, usecols=numeric, **options)
            labels = np.loadtxt(path, dtype=str, usecols=text, **options) if text else None
    except (ValueError, UserWarning, UnicodeDecodeError):
        return None
    if values.shape[0] == 0 or values.shape[1] != len(numeric):
        return None
    if not _fields_per_row_match(path, dialect):  # loadtxt's usecols ignores extra fields
        return None
    frame = {pos: values[:, k] for k, pos in enumerate(numeric)}
    if labels is not None:
        frame[text[0]] = labels[:, 0].astype(object)
    return frame


def _check_size(path: Path, sample: list[str], dialect: Dialect, where: str) -> None:
    """Refuse, before parsing, a file with more cells than mrid reads or this process can hold.

    Cells = rows x fields, rows estimated from the file size and the sample's mean
    line length (a 10-million-row file is estimated in microseconds).
    """
    from ..limits import (
        CSV_ARROW_BYTES_PER_VALUE,
        CSV_BYTES_PER_VALUE,
        MAX_FILE_VALUES_BYTES,
        address_space_limited,
        memory_for,
    )

    data = [ln for ln in sample[dialect.header_line + 1:] if ln.strip()] or sample
    line_bytes = max(1.0, sum(len(ln.encode("utf-8", "replace")) + 1 for ln in data) / len(data))
    rows = int(path.stat().st_size / line_bytes)
    cells = rows * max(1, len(dialect.first_fields))
    if cells * 8 > MAX_FILE_VALUES_BYTES:
        raise LoopFormatError(f"{where}: about {rows} rows x {len(dialect.first_fields)} columns = {cells} values, "
                              f"more than the {MAX_FILE_VALUES_BYTES // 8} values mrid reads from one file "
                              "(see docs/limits.md)")
    per_value = CSV_BYTES_PER_VALUE if address_space_limited() else CSV_ARROW_BYTES_PER_VALUE  # see _parse_frame
    memory_for(cells * per_value, where, f"its about {rows} rows x {len(dialect.first_fields)} columns")


def _fields_per_row_match(path: Path, dialect: Dialect) -> bool:
    """True when every non-blank row below the header has as many fields as the header.

    Counted as separators per line on the raw bytes; a file with quotes (which may hold
    separators) is not counted here: pandas, which counts per row, reads it.
    """
    raw = np.fromfile(path, dtype=np.uint8)
    if np.any(raw == ord('"')):
        return False
    ends = np.flatnonzero(raw == 10)
    if ends.size == 0 or ends[-1] != raw.size - 1:
        ends = np.append(ends, raw.size)
    starts = np.concatenate(([0], ends[:-1] + 1))
    seps = np.concatenate(([0], np.cumsum(raw == ord(dialect.sep), dtype=np.int64)))
    count = seps[ends] - seps[starts]
    length = ends - starts - (raw[np.maximum(ends - 1, 0)] == 13)  # without a '\r' before '\n'
    rows = slice(dialect.header_line + 1, None)
    return bool(np.all((count[rows] == len(dialect.first_fields) - 1) | (length[rows] <= 0)))


def _read_fast(path: Path, dialect: Dialect, used: list[Column]) -> pd.DataFrame:
    """pyarrow engine (multi-threaded): every column, picked by position afterwards."""
    import pandas as pd

    dtype = {dialect.first_fields[c.position]: str for c in used if c.field == "test"} or None
    # encoding utf-8, not utf-8-sig: pyarrow skips a BOM itself, and pandas would
    # otherwise transcode the whole file in Python first
    df = pd.read_csv(path, engine="pyarrow", sep=dialect.sep, header=0,
                     skiprows=dialect.header_line, dtype=dtype, decimal=dialect.decimal,
                     encoding="utf-8")
    if df.shape[1] != len(dialect.first_fields):
        raise ValueError("the parser found another number of columns")
    df = df.iloc[:, [c.position for c in used]]
    df.columns = [c.position for c in used]
    return df


def _parse_frame(path: Path, dialect: Dialect, used: list[Column], where: str) -> pd.DataFrame | dict:
    """The used columns of the file: numpy for a small plain file, else pandas
    (pyarrow engine when it can); a frame or a dict of arrays, by column position."""
    small = _read_small(path, dialect, used)
    if small is not None:
        return small
    import pandas as pd

    # Arrow reserves address space per thread and aborts (SIGABRT) when a ulimit -v denies it:
    # under such a limit the C engine reads, which raises MemoryError instead
    from ..limits import address_space_limited

    if dialect.has_header and dialect.sep != WHITESPACE and not dialect.comments and not address_space_limited():
        try:
            return _read_fast(path, dialect, used)
        except Exception:  # noqa: BLE001  (comments further down, ragged rows): the C engine says what
            pass
    positions = [c.position for c in used]
    max_line_bytes(path, error=LoopFormatError)  # one 10 MB line makes the C engine abort (bad_alloc)
    skip = dialect.header_line + (1 if dialect.has_header else 0)
    n_fields = len(dialect.first_fields)
    try:
        # every field named, none picked by usecols: the C engine then refuses a row with
        # more fields than the header (with usecols it would drop them: '1,5' read as 1)
        frame = pd.read_csv(path, engine="c", sep=dialect.sep, header=None, names=list(range(n_fields)),
                            skiprows=skip, index_col=False,
                            dtype={c.position: str for c in used if c.field == "test"} or None,
                            decimal=dialect.decimal, comment="#", skip_blank_lines=True,
                            encoding="utf-8-sig")
        return frame[positions]
    except pd.errors.EmptyDataError:
        raise LoopFormatError(f"{where}: no data rows below the header") from None
    except pd.errors.ParserError as exc:
        extra = _EXTRA_FIELDS.search(str(exc))
        if extra is None:
            raise LoopFormatError(f"{where}: cannot parse ({dialect.describe()}): "
                                  f"{str(exc).strip().splitlines()[0]}") from None
        line, saw = int(extra.group(1)), int(extra.group(2))  # pandas counts the skipped lines too
        raise LoopFormatError(f"{where}: line {line}: {saw} fields, but the header has {n_fields} "
                              f"({dialect.describe()}; a decimal comma in a comma-separated file?)") from None
    except Exception as exc:  # UnicodeDecodeError, ValueError
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LoopFormatError(f"{where}: cannot parse ({dialect.describe()}): {msg}") from None


def _unit_factors(used: list[Column], units: str | Mapping[str, str] | None, kind: str,
                  where: str) -> tuple[dict[str, float], dict[str, str]]:
    """SI factor and unit as written of every used column (``units`` for unitless headers)."""
    defaults = parse_units_option(units, where)
    load_field = "torque" if kind == "rotary" else "force"
    other_load = "force" if kind == "rotary" else "torque"
    if other_load in defaults:
        raise LoopFormatError(f"{where}: the units option gives {other_load}={defaults[other_load]}, but "
                              f"the file's load is {load_field} (a {kind} record)")
    for field, unit in defaults.items():  # every unit given must fit its field, used here or not
        si_factor(field, unit, kind, f"{where}: units option {field}={unit}")
    factors, found = {}, {}
    for c in used:
        if c.field == "test":
            continue
        if c.unit is not None and c.field in defaults and defaults[c.field] != c.unit and \
                si_factor(c.field, c.unit, kind, where) != si_factor(c.field, defaults[c.field], kind, where):
            raise LoopFormatError(f"{where}: column {c.raw!r} gives its unit, and the units option "
                                  f"says {c.field}={defaults[c.field]}; give one")
        unit = c.unit if c.unit is not None else defaults.get(c.field)
        if unit is None and c.field == "current" and \
                normalise_name(split_unit(c.raw)[0].rsplit(".", 1)[-1]) in VOLTAGE_NAMES:
            unit = "V"  # a column named voltage without a unit holds volts
        factors[c.field] = si_factor(c.field, unit, kind, f"{where}: column {c.raw!r}")
        found[c.field] = unit if unit is not None else UNITS[kind].get(
            "load" if c.field == load_field else c.field)
    if "current" not in found and "current" in defaults:  # --current or a file name's current
        found["current"] = defaults["current"]
    return factors, found


def file_command_unit(units_found: Mapping[str, str]) -> str:
    """``"V"`` when the file's current field is in a voltage unit, else ``"A"``."""
    return command_unit_of(units_found.get("current"))


def _conditions_in_si(conditions: Mapping[str, Any], units: str | Mapping[str, str] | None,
                      units_found: Mapping[str, str], kind: str, where: str) -> dict[str, Any]:
    """File-name numbers in SI: amplitude in the displacement's unit (or ``amplitude=``),
    current in A (or ``current=``), frequency in Hz (or ``frequency=``)."""
    given = parse_units_option(units, where)
    unit_of = {"amplitude": given.get("amplitude", units_found.get("displacement")),
               "current": given.get("current"), "frequency": given.get("frequency")}
    return {k: v if k == "test" else v * si_factor(k, unit_of[k], kind, f"{where}: units of {k}")
            for k, v in conditions.items()}


def _si_data(df: pd.DataFrame, used: list[Column], factors: dict[str, float], dialect: Dialect,
             where: str) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Numeric columns in SI, and the test ids (None without a test column)."""
    line0 = dialect.first_data_line
    data: dict[str, np.ndarray] = {}
    tests = None
    for c in used:
        if c.field == "test":
            col = df[c.position]
            missing = (col == "") if isinstance(col, np.ndarray) else col.isna().to_numpy()
            if missing.any():
                i = int(np.flatnonzero(missing)[0])
                raise LoopFormatError(f"{where}: column {c.raw!r}, line {i + line0}: missing test id")
            tests = col if isinstance(col, np.ndarray) else col.to_numpy(dtype=object)
        elif c.field in _NUMERIC:
            arr = numeric_column(df[c.position], where, c.raw, line0, dialect.decimal)
            data[c.field] = arr * factors[c.field] if factors[c.field] != 1.0 else arr
    return data, tests


def _test_selections(tests: np.ndarray | None, n: int) -> list[tuple[np.ndarray | slice, str | None]]:
    """Rows of each test id in order of first appearance (a slice when contiguous)."""
    if tests is None:
        return [(slice(0, n), None)]
    codes, uniq = _factorize(tests)
    if np.count_nonzero(np.diff(codes)) + 1 == len(uniq):
        edges = np.concatenate(([0], np.flatnonzero(np.diff(codes)) + 1, [n]))
        return [(slice(int(a), int(b)), str(uniq[codes[a]]))
                for a, b in zip(edges[:-1], edges[1:], strict=True)]
    order = np.argsort(codes, kind="stable")
    parts = np.split(order, np.cumsum(np.bincount(codes, minlength=len(uniq)))[:-1])
    return [(rows, str(uniq[k])) for k, rows in enumerate(parts)]


def _factorize(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(codes, uniques) in order of first appearance, as ``pandas.factorize``."""
    if labels.shape[0] > 100_000:  # pandas hashes; sorting millions of strings is slower
        import pandas as pd

        return pd.factorize(labels)
    uniq, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[inverse.ravel()], uniq[order]


def _sub(rows: np.ndarray | slice, a: int, b: int) -> np.ndarray | slice:
    if isinstance(rows, slice):
        return slice(rows.start + a, rows.start + b)
    return rows[a:b]


def _current_name(current: float, tolerance: float, unit: str = "A") -> str:
    digits = max(0, int(-np.floor(np.log10(tolerance))))  # 20 mA tolerance: 0.501 A -> '0.5A'
    return f"{round(current, digits):g}{unit}"


def record_rows(current: np.ndarray, tests: np.ndarray | None, tolerance: float | None,
                where: str, line0: int, unit: str = "A", *, time: np.ndarray | None = None, command: str = "auto",
                measured: bool = True) -> list[tuple[np.ndarray | slice, str, float, str | None, bool]]:
    """(rows, test id, current [A or V], nominal test, varying) of every record: test groups cut at
    setpoints, or kept whole when their command varies (``command``: :data:`COMMAND_MODES`)."""
    if command not in COMMAND_MODES:
        raise LoopFormatError(f"{where}: command must be one of {', '.join(COMMAND_MODES)}, got {command!r}")
    tol = default_tolerance(current) if tolerance is None else float(tolerance)
    found = []
    for rows, test in _test_selections(tests, current.shape[0]):
        start = rows.start if isinstance(rows, slice) else 0
        rwhere = where if test is None else f"{where} (test {test!r})"
        part = current[rows]
        varying = measured and (command == "varying" or (
            command == "auto" and command_varies(part, None if time is None else time[rows], tol, where=rwhere,
                                                 line0=line0 + start)))
        if varying:
            found.append((rows, test, float(np.median(part)), True))
            continue
        runs = group_setpoints(part, tol, where=rwhere, line0=line0 + start)
        why = (switching(runs, None if time is None else time[rows], count=False)
               if command == "setpoints" and measured else None)
        if why is not None:
            raise LoopFormatError(f"{rwhere}: the current switches: {why}; it is a varying command "
                                  "(read it with --command varying or auto)")
        for sp in runs:
            found.append((_sub(rows, sp.start, sp.stop), test, sp.current, False))
    counts: dict[str, int] = {}
    out = []
    for rows, test, cur, varying in found:
        several = test is not None and sum(1 for f in found if f[1] == test) > 1
        name = test if test is not None and not several else (
            f"{test}@{cur:g}{unit}" if test is not None else ("varying" if varying else _current_name(cur, tol, unit)))
        counts[name] = counts.get(name, 0) + 1
        # a test id run at several currents names a nominal test; a one-record id does not
        out.append((rows, name if counts[name] == 1 else f"{name}#{counts[name]}", cur,
                    test if several else None, varying))
    return out


def _file_current(data: dict[str, np.ndarray], n: int, current: float | None,
                  conditions: Mapping[str, Any], where: str) -> np.ndarray:
    """The current per sample: the column, ``current=``, or the file name's current group."""
    given = [name for name, ok in (("a current column", "current" in data),
                                   ("the current option", current is not None),
                                   ("the file name", "current" in conditions)) if ok]
    if len(given) > 1:
        raise LoopFormatError(f"{where}: the current is given twice ({' and '.join(given)})")
    if "current" in data:
        return data["current"]
    if not given:
        raise LoopFormatError(f"{where}: no current column; give --current I [A] (one file) or a "
                              "--pattern with a (?P<current>...) group for the file names")
    value = float(current if current is not None else conditions["current"])
    if not np.isfinite(value):
        raise LoopFormatError(f"{where}: current {value!r} is not finite")
    return np.full(n, value)


def read_csv(path: str | os.PathLike[str], *, kind: str | None = None,
             units: str | Mapping[str, str] | None = None, sep: str | None = None,
             decimal: str | None = None, columns: str | Sequence[str] | None = None,
             rename: str | Sequence[str] | Mapping[str, str] | None = None,
             current: float | None = None, current_tolerance: float | None = None,
             pattern: str | None = None, decimal_mark: str = ".",
             test: str | None = None, command: str = "auto") -> RecordSet:
    """Read a long-format delimited loop file (CSV, TSV, ``;`` with decimal comma, ...).

    Parameters
    ----------
    path : path-like
        The file.
    kind : {"rotary", "linear"}, optional
        Expected kind; by default taken from the load column (torque or force).
    units : str or mapping, optional
        Units of columns whose header has none, e.g. ``"displacement=deg"``; a unit
        given by the header and differently here is refused.  Default: SI.
    sep, decimal : str, optional
        Force the separator (``","``, ``";"``, ``"tab"``, ``"|"``, ``"whitespace"``) or
        the decimal mark (``"."``, ``","``); detected by default.
    columns : str or sequence of str, optional
        The file's fields in column order (``"time,skip,current,displacement,torque"``),
        replacing the header; required for a headerless file.
    rename : str, sequence of str or mapping, optional
        ``"old=new"`` items mapping one header to another (``"Mz=torque[N*m]"``).
    current : float, optional
        Coil current [A] of a file without a current column.
    current_tolerance : float, optional
        Setpoint grouping tolerance [A] (default: 2 % of the current range, at least 5 mA).
    pattern, decimal_mark : str, optional
        Conditions from the file name (:mod:`mrid.loops.filenames`).
    test : str, optional
        Test id of a file without a test column or ``test`` name group.
    command : {"auto", "setpoints", "varying"}
        How a test's current column is read: ``"setpoints"`` cuts it into one record per
        setpoint; ``"varying"`` keeps each test whole with its command sample by sample
        (a random or switching command, :attr:`LoopRecord.varying_command`); ``"auto"``
        (default) is ``"varying"`` for a test whose command wanders or switches
        (:func:`mrid.loops.setpoints.command_varies`) and ``"setpoints"`` otherwise.

    Returns
    -------
    RecordSet
        One record per (test, current setpoint), SI units, in file order; each
        record's current is the median of its samples, the samples themselves are
        its ``current_trace``.

    Raises
    ------
    LoopFormatError
        Missing or empty file, an unmappable or ambiguous header, missing columns, a
        non-numeric, NaN or infinite cell (with its line), non-monotonic or duplicated
        time, mixed units, a current that wanders between setpoints.
    """
    path = Path(path)
    where = str(path)
    sample = open_sample(path, where)
    dialect = detect_dialect(sample, where, sep=sep, decimal=decimal)
    log.debug("%s: %s", where, dialect.describe())
    _check_size(path, sample, dialect, where)
    layout = file_layout(dialect, where, columns=columns, rename=parse_rename(rename, where))
    conditions: dict[str, Any] = {}
    if pattern is not None:
        conditions = name_conditions(compile_pattern(pattern, where), path.name, decimal_mark,
                                     where, {})
    if test is not None:
        conditions.setdefault("test", test)
    needs = ("time", "displacement") if current is not None or "current" in conditions else \
        ("time", "current", "displacement")
    require_fields(layout, needs, where, dialect.header_line + 1)
    used = used_columns(layout)
    kind = kind_of([c.field for c in used], kind, where)
    factors, units_found = _unit_factors(used, units, kind, where)
    conditions = _conditions_in_si(conditions, units, units_found, kind, where)
    df = _parse_frame(path, dialect, used, where)
    if (len(next(iter(df.values()))) if isinstance(df, dict) else len(df)) == 0:
        raise LoopFormatError(f"{where}: no data rows below the header")
    data, tests = _si_data(df, used, factors, dialect, where)
    del df
    n = data["time"].shape[0]
    trace = _file_current(data, n, current, conditions, where)
    records = _build_records(data, tests, trace, kind, current_tolerance, conditions,
                             {c.field: c.raw for c in used}, where, dialect.first_data_line,
                             units_found, measured="current" in data, command=command)
    return RecordSet(records, metadata={"source": where, "format": "csv",
                                        "units": dict(units_found),
                                        "dialect": dialect.describe()})


def _build_records(data: dict[str, np.ndarray], tests: np.ndarray | None, trace: np.ndarray,
                   kind: str, tolerance: float | None, conditions: Mapping[str, Any],
                   raw_names: Mapping[str, str], where: str, line0: int,
                   units_found: Mapping[str, str], measured: bool = True,
                   command: str = "auto") -> list[LoopRecord]:
    """Records cut at test ids and current setpoints; ``measured``: the current is a column
    (kept as each record's ``current_trace``), not a constant from ``--current`` or a file name."""
    load_field = "torque" if kind == "rotary" else "force"
    if tests is None and "test" in conditions:
        tests = np.full(trace.shape[0], conditions["test"], dtype=object)
    records = []
    command_unit = file_command_unit(units_found)
    for rows, name, cur, nominal, varying in record_rows(trace, tests, tolerance, where, line0, command_unit,
                                                          time=data["time"], command=command, measured=measured):
        rwhere = f"{where} (record {name!r})"
        t = data["time"][rows]
        check_time(t, rows, rwhere, line0)
        fields: dict[str, Any] = {k: conditions[k] for k in ("frequency", "amplitude")
                                  if k in conditions}
        for opt in ("frequency", "amplitude"):
            if opt in data:
                fields[opt] = _constant(data[opt][rows], rwhere, raw_names[opt])
        meta: dict[str, Any] = {"source": rwhere, "file": where, "units": dict(units_found)}
        if nominal is not None:
            meta["nominal_test"] = nominal
        records.append(LoopRecord(
            time=t, displacement=data["displacement"][rows], load=data[load_field][rows],
            current=cur, kind=kind,  # type: ignore[arg-type]
            velocity=data["velocity"][rows] if "velocity" in data else None,
            test=name, metadata=meta, current_trace=trace[rows] if measured else None,
            command_unit=command_unit, varying_command=varying, **fields))
    return records


def write_csv(records: RecordSet | Sequence[LoopRecord], path: str | os.PathLike[str]) -> None:
    """Write records as a long-format CSV in SI, units in the header, atomically.

    Floats are written with Python's shortest round-trip representation, so reading
    the file back with :func:`read_csv` gives the same numbers bit for bit.  A
    record's measured ``current_trace`` is written as its current column when it has
    one (its median is the record's current), else the constant current; a command
    voltage is written as ``voltage[V]``.
    ``velocity``, ``frequency`` and ``amplitude`` columns are written when every
    record has them.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Records of one kind.
    path : path-like
        Output file; replaced only once it is completely written.
    """
    import pandas as pd

    records = records if isinstance(records, RecordSet) else RecordSet(records)
    kind = records.kind
    u = UNITS[kind]
    load = "torque" if kind == "rotary" else "force"
    command = "voltage[V]" if records.command_unit == "V" else "current[A]"
    has_v = all(r.velocity is not None for r in records)
    has_f = all(r.frequency is not None for r in records)
    has_a = all(r.amplitude is not None for r in records)
    parts = []
    for r in records:
        cols: dict[str, Any] = {
            "test": np.full(r.n_samples, r.test, dtype=object),
            command: r.current_trace if r.current_trace is not None
            else np.full(r.n_samples, r.current),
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
