"""MATLAB files (``.mat``): v4-v7 through ``scipy.io.loadmat``, v7.3 through h5py.

Every numeric variable with one value per sample is a column: a vector ``t`` is the
column ``t``; an N x k matrix ``data`` gives ``data_1`` ... ``data_k`` in MATLAB's
column order (a k x N matrix is read the same way, by rows); a field of a 1 x 1
struct is ``S.field`` (nested: ``S.a.b``).  A scalar whose name is a condition
(``current``, ``voltage``, ``frequency``, ``amplitude``) applies to every sample.
Names then go through the one rename map of every reader (``t`` is time, ``F`` force,
``D``/``disp`` displacement; a struct field by its own name when the full name is
unknown), and ``columns``, ``rename``, ``units``, ``current`` apply as for a CSV
file.  ``-v`` logs what was found and what was left out (text, cells, sparse or
logical arrays, arrays of another length).  N, the number of samples, is the
longest vector or matrix side in the file.

The limits of the HDF5 reader hold (``docs/limits.md``): a v7.3 file is read with
hard links only and every dataset's declared size checked before it is read; a
v5 file's elements are measured before ``loadmat`` reads them (a compressed element
is decompressed in bounded chunks and counted, so a small file that inflates to
gigabytes is refused before anything is allocated); structs nest at most
:data:`MAX_STRUCT_DEPTH` levels.

A typical rig file, a time vector ``t`` and an N x 3 matrix ``data`` of
displacement [mm], velocity [mm/s] and force [N]::

    read_loops("run1.mat", rename=["data_1=displacement[mm]", "data_2=velocity[mm/s]",
                                   "data_3=force[N]"], current=0.5)
"""

from __future__ import annotations

import logging
import math
import os
import struct
import warnings
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import LoopFormatError
from ..limits import MAX_DATASET_BYTES, decoded_text, hdf5_array, hdf5_members, is_special, regular_file
from ._columns import canonical_field, normalise_name
from .csv_io import _build_records, _conditions_in_si, _file_current, _unit_factors, check_time
from .filenames import compile_pattern, name_conditions
from .headers import Column, parse_header
from .layout import kind_of, parse_columns, parse_rename, require_fields, used_columns
from .record import RecordSet

log = logging.getLogger("mrid")

#: deepest nesting of MATLAB structs read (``S.a.b`` is 2 levels)
MAX_STRUCT_DEPTH = 8
#: the conditions a scalar variable may give (applies to every sample)
_SCALAR_FIELDS = ("current", "frequency", "amplitude")
#: scalars that give the sampling step [s] or rate [Hz] of a file without a time vector
_SAMPLE_STEP = ("ts", "dt", "sample_time", "sampling_time", "t_s")
_SAMPLE_RATE = ("fs", "sample_rate", "sampling_rate", "sampling_frequency", "f_s")
_MI_COMPRESSED = 15
_CHUNK = 2**20


def mat_version(path: str | os.PathLike[str]) -> str | None:
    """``"7.3"``, ``"5"`` (v5-v7), ``"4"`` or None (not a MAT file), from the file's first bytes
    (None for FIFOs and devices: never opened, an open would block)."""
    if is_special(path) or not Path(path).is_file():
        return None
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError:
        return None
    if head.startswith(b"MATLAB 7.3 MAT-file"):
        return "7.3"
    if head.startswith(b"MATLAB 5.0 MAT-file") or (len(head) == 128 and head[126:128] in (b"IM", b"MI")):
        return "5"
    return "4" if Path(path).suffix.lower() == ".mat" else None


def is_mat(path: str | os.PathLike[str]) -> bool:
    """True for a ``.mat`` suffix or a MATLAB v5/v7.3 header."""
    return Path(path).suffix.lower() == ".mat" or mat_version(path) in ("5", "7.3")


# ---- sizes before reading ------------------------------------------------------------------

def _v5_element_sizes(path: Path, where: str) -> None:
    """Refuse a v5 file whose elements hold more than ``max_bytes`` in all, before loadmat reads them.

    Only the 8-byte tag of each top-level element is read (type, byte count); a
    compressed element is inflated in chunks of at most 1 MiB and counted, never kept.
    """
    max_bytes = MAX_DATASET_BYTES
    total = 0
    with open(path, "rb") as fh:
        head = fh.read(128)
        order = "<" if head[126:128] == b"IM" else ">"
        while True:
            tag = fh.read(8)
            if len(tag) < 8:
                return
            dtype, nbytes = struct.unpack(order + "II", tag)
            if dtype != _MI_COMPRESSED:
                total += nbytes
                fh.seek(nbytes, os.SEEK_CUR)
            else:
                inflate, remaining = zlib.decompressobj(), nbytes
                while remaining > 0:
                    chunk = fh.read(min(remaining, _CHUNK))
                    if not chunk:
                        break
                    remaining -= len(chunk)
                    while chunk:
                        try:
                            total += len(inflate.decompress(chunk, _CHUNK))
                        except zlib.error as exc:
                            raise LoopFormatError(f"{where}: a compressed variable is corrupt ({exc})") from None
                        if total > max_bytes:
                            break
                        chunk = inflate.unconsumed_tail
                    if total > max_bytes:
                        break
            if total > max_bytes:
                raise LoopFormatError(f"{where}: the variables hold more than {max_bytes} bytes "
                                      "(uncompressed), more than mrid reads (see docs/limits.md)")


# ---- variables -----------------------------------------------------------------------------

def _deeper(name: str, depth: int, where: str) -> int:
    if depth >= MAX_STRUCT_DEPTH:
        raise LoopFormatError(f"{where}: struct {name!r} nests deeper than {MAX_STRUCT_DEPTH} levels "
                              "(mrid reads at most that)")
    return depth + 1


def _walk_v5(name: str, value: Any, depth: int, where: str, out: list[tuple[str, np.ndarray]],
             left: list[str]) -> None:
    """Numeric arrays of a loadmat value, struct fields flattened to ``S.field``."""
    if isinstance(value, np.ndarray) and value.dtype.names:  # a struct (struct_as_record)
        if value.size != 1:
            left.append(f"{name} (struct array {value.shape})")
            return
        element = value.reshape(-1)[0]
        for field in value.dtype.names:
            _walk_v5(f"{name}.{field}", element[field], _deeper(name, depth, where), where, out, left)
    elif isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        out.append((name, value))
    else:
        dtype = getattr(value, "dtype", None)
        what = type(value).__name__ if dtype is None else "text" if dtype.kind in "US" else str(dtype)
        left.append(f"{name} ({what})")


def _variables_v5(path: Path, where: str) -> tuple[list[tuple[str, np.ndarray]], list[str]]:
    from scipy.io import loadmat

    if mat_version(path) == "5":
        _v5_element_sizes(path, where)
    elif path.stat().st_size > MAX_DATASET_BYTES:  # v4: no compression, the file is the data
        raise LoopFormatError(f"{where}: larger than the {MAX_DATASET_BYTES} bytes mrid reads")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # MatReadWarning on odd headers: what is read is checked below
            data = loadmat(path, squeeze_me=False, struct_as_record=True, chars_as_strings=True,
                           spmatrix=False)
    except RecursionError:
        raise LoopFormatError(f"{where}: structs nest too deep to read") from None
    except Exception as exc:  # noqa: BLE001  (MatReadError, ValueError, zlib.error, TypeError ...)
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LoopFormatError(f"{where}: not a readable MATLAB file ({msg})") from None
    out: list[tuple[str, np.ndarray]] = []
    left: list[str] = []
    for name, value in data.items():
        if not name.startswith("__"):  # __header__, __version__, __globals__
            _walk_v5(name, value, 0, where, out, left)
    return out, left


def _h5_class(obj: Any) -> str:
    value = obj.attrs.get("MATLAB_class", b"")
    return value.decode("ascii", "replace") if isinstance(value, bytes | np.bytes_) else str(value)


def _walk_v73(name: str, obj: Any, depth: int, where: str, out: list[tuple[str, np.ndarray]],
              left: list[str]) -> None:
    """Numeric datasets of a v7.3 file (HDF5), in MATLAB's orientation, struct groups flattened."""
    import h5py

    cls = _h5_class(obj)
    if isinstance(obj, h5py.Group):
        if "MATLAB_sparse" in obj.attrs or cls not in ("struct", ""):
            left.append(f"{name} ({cls or 'group'})")
            return
        for field, member in hdf5_members(obj, f"{where}:/{name}", LoopFormatError):
            _walk_v73(f"{name}.{field}", member, _deeper(name, depth, where), where, out, left)
        return
    if not isinstance(obj, h5py.Dataset) or cls in ("char", "cell", "logical") or obj.dtype.kind not in "iuf" \
            or "MATLAB_empty" in obj.attrs or obj.ndim > 2:
        left.append(f"{name} ({cls or obj.dtype})")
        return
    arr = hdf5_array(obj, f"{where}:/{name.replace('.', '/')}", LoopFormatError, max_bytes=MAX_DATASET_BYTES,
                     ndim=None)
    out.append((name, arr.T))  # HDF5 holds MATLAB's column-major arrays transposed


def _variables_v73(path: Path, where: str) -> tuple[list[tuple[str, np.ndarray]], list[str]]:
    import h5py

    try:
        fh = h5py.File(path, "r")
    except OSError as exc:
        raise LoopFormatError(f"{where}: not a readable MATLAB v7.3 (HDF5) file ({exc})") from None
    out: list[tuple[str, np.ndarray]] = []
    left: list[str] = []
    with fh, decoded_text(where, LoopFormatError):
        for name, obj in hdf5_members(fh, where, LoopFormatError):
            if not name.startswith("#"):  # #refs#, #subsystem#: MATLAB's own bookkeeping
                _walk_v73(name, obj, 0, where, out, left)
    return out, left


def _is_time(values: np.ndarray) -> bool:
    """Strictly increasing at a steady step (within 1 %): a time base, not a signal."""
    d = np.diff(values)
    return d.size > 2 and bool(d.min() > 0) and float(d.max() - d.min()) <= 0.01 * float(np.median(d))


def _signals(variables: list[tuple[str, np.ndarray]]) -> list[tuple[str, np.ndarray]]:
    """Simulink's To Workspace forms as plain columns: a structure with time ``S.time`` and
    ``S.signals.values`` becomes ``S.time`` and ``S``; an N x 2 array ``[t, u]`` whose first
    column is a time base becomes ``S.time`` and ``S``."""
    out = []
    for name, a in variables:
        if name.endswith(".signals.values"):
            out.append((name.removesuffix(".signals.values"), a))
            continue
        if a.ndim == 2 and min(a.shape) == 2 and a.size > 4:
            cols = a if a.shape[1] == 2 else a.T
            if _is_time(cols[:, 0]) and not _is_time(cols[:, 1]):
                out += [(f"{name}.time", cols[:, 0]), (name, cols[:, 1])]
                continue
        out.append((name, a))
    return out


def _one_time(names: list[str], arrays: list[np.ndarray], where: str) -> tuple[list[str], list[np.ndarray]]:
    """Time bases that agree (each Simulink signal logs its own) kept once: the first."""
    times = [i for i, n in enumerate(names) if canonical_field(n.rsplit(".", 1)[-1]) == "time"]
    if len(times) < 2 or not all(np.allclose(arrays[i], arrays[times[0]], rtol=1e-9, atol=0.0) for i in times):
        return names, arrays
    drop = set(times[1:])
    log.info("%s: %s give the same time as %s: read once", where, ", ".join(names[i] for i in drop),
             names[times[0]])
    keep = [i for i in range(len(names)) if i not in drop]
    return [names[i] for i in keep], [arrays[i] for i in keep]


def mat_columns(path: str | os.PathLike[str]) -> tuple[list[str], list[np.ndarray], list[str]]:
    """The per-sample columns of a MAT file: names, arrays (all of N samples), and what was left out.

    Raises
    ------
    LoopFormatError
        Not a readable MAT file, too large, structs nested too deep, no numeric vector.
    """
    path = Path(path)
    where = str(path)
    regular_file(path, LoopFormatError)  # before any open: a FIFO or device never blocks
    reader = _variables_v73 if mat_version(path) == "7.3" else _variables_v5
    variables, left = reader(path, where)
    variables = _signals(variables)
    sides = [max(a.shape) for _, a in variables if a.ndim <= 2 and a.size > 1]
    if not sides:
        raise LoopFormatError(f"{where}: holds no numeric vector (found: {', '.join(left) or 'nothing'})")
    n = max(sides)
    names: list[str] = []
    arrays: list[np.ndarray] = []
    step = None
    for name, a in variables:
        if a.size == 1:
            leaf, value = normalise_name(name.rsplit(".", 1)[-1]), float(a.reshape(-1)[0])
            if leaf in _SAMPLE_STEP + _SAMPLE_RATE and math.isfinite(value) and value > 0:
                step = (name, value if leaf in _SAMPLE_STEP else 1.0 / value)
            elif canonical_field(name.rsplit(".", 1)[-1]) in _SCALAR_FIELDS:
                names.append(name)
                arrays.append(np.full(n, value))
            else:
                left.append(f"{name} (a scalar)")
        elif a.ndim <= 2 and (a.size == n or (a.ndim == 2 and n in a.shape)):
            if a.ndim == 1 or 1 in a.shape:
                names.append(name)
                arrays.append(a.reshape(-1))
                continue
            cols = a if a.shape[0] == n else a.T  # MATLAB's N x k; k x N read by rows
            for j in range(cols.shape[1]):
                names.append(f"{name}_{j + 1}")
                arrays.append(np.ascontiguousarray(cols[:, j]))
        else:
            left.append(f"{name} ({' x '.join(map(str, a.shape))}, not {n} samples)")
    names, arrays = _one_time(names, arrays, where)
    if step is not None and not any(canonical_field(n.rsplit(".", 1)[-1]) == "time" for n in names):
        names.insert(0, "time")  # no time vector: the samples are step apart, from 0
        arrays.insert(0, np.arange(n) * step[1])
        log.info("%s: no time vector: time from %s (a step of %g s)", where, step[0], step[1])
    log.info("%s: MATLAB v%s, %d samples; columns %s", where, mat_version(path), n, ", ".join(names))
    if left:
        log.info("%s: left out %s", where, ", ".join(left))
    return names, arrays, left


def _layout(names: Sequence[str], where: str, columns: str | Sequence[str] | None,
            rename: Mapping[str, str]) -> list[Column]:
    """Fields of the columns: ``columns`` in order, or the names (``rename`` first) through the aliases."""
    if columns is not None:
        fields = parse_columns(columns, where)
        if len(fields) != len(names):
            raise LoopFormatError(f"{where}: the file has {len(names)} columns ({', '.join(names)}), "
                                  f"the columns option gives {len(fields)}")
        return [Column(i, n, f, None) for i, (n, f) in enumerate(zip(names, fields, strict=True))]
    lowered = [n.lower() for n in names]
    for old in rename:
        if old not in lowered:
            raise LoopFormatError(f"{where}: --rename: no column {old!r} in the file "
                                  f"(found {', '.join(names)})")
    out: list[Column] = []
    seen: dict[str, Column] = {}
    for i, name in enumerate(names):
        head = rename.get(name.lower(), name)
        c = parse_header(head, i)
        if c.field is None and "." in head:  # a struct field by its own name: data.force is force
            leaf = parse_header(head.rsplit(".", 1)[-1], i)
            c = Column(i, head, leaf.field, leaf.unit)
        if c.field is not None and c.field in seen:
            raise LoopFormatError(f"{where}: ambiguous variables: {seen[c.field].raw!r} and {c.raw!r} both "
                                  f"map to {c.field}; rename one with --rename or give --columns")
        if c.field is not None:
            seen[c.field] = c
        out.append(c)
    return out


#: a velocity column within this relative RMS of a multiple of d(displacement)/dt is its velocity
INFER_TOLERANCE = 0.25


def infer_roles(time: np.ndarray, columns: Sequence[np.ndarray]) -> tuple[int, int, int] | None:
    """(displacement, velocity, force) positions among three unnamed columns, or None.

    The velocity is the column that best matches a multiple of the time derivative of
    another (relative RMS mismatch below :data:`INFER_TOLERANCE`), the multiple being a
    power of ten (the ratio of their units: 1 for mm and mm/s, 1000 for m and mm/s), so
    a viscous force (c times the velocity) is not taken for a velocity; that other column
    is the displacement, the third the force.  None when no pair matches, or when two
    pairs match about as well.
    """
    if len(columns) != 3:
        return None
    fits = []
    for i in range(3):
        slope = np.gradient(columns[i], time)
        gg = float(slope @ slope)
        for j in range(3):
            v = columns[j]
            if i == j or gg == 0.0 or not np.any(v):
                continue
            k = float(slope @ v) / gg
            if k <= 0 or abs(np.log10(k) - round(np.log10(k))) > 0.02:
                continue  # units of a length and its rate differ by a power of ten (mm and mm/s: 1)
            fits.append((float(np.sqrt(np.mean((v - k * slope) ** 2) / np.mean(v * v))), i, j))
    fits.sort()
    if not fits or fits[0][0] > INFER_TOLERANCE or (len(fits) > 1 and fits[1][0] < 2 * fits[0][0]
                                                      and fits[1][1:] != fits[0][1:]):
        return None
    _, i, j = fits[0]
    return i, j, 3 - i - j


def _inferred_layout(layout: list[Column], arrays: Sequence[np.ndarray], where: str) -> list[Column]:
    """Name three unnamed columns displacement, velocity, force by how they relate (a rig's N x 3
    matrix beside its time vector), when nothing in the file names a displacement or a load."""
    fields = {c.field for c in layout}
    unnamed = [c for c in layout if c.field is None]
    if "time" not in fields or fields & {"displacement", "torque", "force"} or len(unnamed) != 3:
        return layout
    time = arrays[next(c.position for c in layout if c.field == "time")]
    roles = infer_roles(time, [arrays[c.position] for c in unnamed])
    if roles is None:
        return layout
    named = dict(zip((unnamed[k].position for k in roles), ("displacement", "velocity", "force"), strict=True))
    log.warning("%s: read %s as displacement, velocity (its time derivative) and force by how they relate, "
                "in SI units unless --units says otherwise; name them with --rename (e.g. %s=displacement[mm]) "
                "or --columns to be sure", where, ", ".join(unnamed[k].raw for k in roles),
                unnamed[roles[0]].raw)
    return [Column(c.position, c.raw, named[c.position], c.unit) if c.position in named else c for c in layout]


def _require_variables(layout: list[Column], needs: Sequence[str], where: str) -> None:
    """The missing-fields error in a MAT file's terms (variables, not header lines)."""
    fields = {c.field for c in layout}
    missing = [f for f in needs if f not in fields]
    if not fields & {"torque", "force"}:
        missing.append("torque or force")
    if missing == ["current"]:
        require_fields(layout, needs, where, 1)  # the one message about a missing current
    if missing:
        found = ", ".join(f"{c.raw} -> {c.field or 'ignored'}" for c in layout)
        raise LoopFormatError(
            f"{where}: cannot map the variables to loop columns: missing {', '.join(missing)}; found {found}; "
            "name them with --rename NAME=field[unit] (e.g. data_1=displacement[mm]) or give their fields in "
            "this order with --columns (e.g. time,displacement,velocity,force)")


def read_mat(path: str | os.PathLike[str], *, kind: str | None = None,
             units: str | Mapping[str, str] | None = None, columns: str | Sequence[str] | None = None,
             rename: str | Sequence[str] | Mapping[str, str] | None = None,
             current: float | None = None, current_tolerance: float | None = None,
             pattern: str | None = None, decimal_mark: str = ".", test: str | None = None) -> RecordSet:
    """Read loop records from a MATLAB file (v4-v7 by scipy, v7.3 by h5py).

    Parameters
    ----------
    path : path-like
        The ``.mat`` file.
    kind : {"rotary", "linear"}, optional
        Expected kind; by default from the load column (torque or force).
    units : str or mapping, optional
        Units of the columns, e.g. ``"displacement=mm,velocity=mm/s,force=N"`` (a MAT
        file stores none); SI by default.
    columns : str or sequence of str, optional
        The fields of the file's columns in the order ``-v`` lists them
        (``"time,displacement,velocity,force"`` for ``t`` and an N x 3 ``data``).
    rename : str, sequence of str or mapping, optional
        ``"data_3=force[N]"`` items naming one column each (a unit may follow).
    current : float, optional
        The command of a file without a current column [A, or V with ``units="current=V"``].
    current_tolerance : float, optional
        Setpoint grouping tolerance [A or V] of a measured current column.
    pattern, decimal_mark : str, optional
        Conditions from the file name (:mod:`mrid.loops.filenames`).
    test : str, optional
        Test id of the file's record.

    Returns
    -------
    RecordSet
        One record per current setpoint, SI units.

    Raises
    ------
    LoopFormatError
        An unreadable, oversized or too deeply nested file, unmappable or ambiguous
        variables, missing fields, NaN/inf samples, non-monotonic time, mixed units.
    """
    path = Path(path)
    where = str(path)
    names, arrays, _ = mat_columns(path)
    layout = _layout(names, where, columns, parse_rename(rename, where))
    if columns is None:
        layout = _inferred_layout(layout, arrays, where)
    conditions: dict[str, Any] = {}
    if pattern is not None:
        conditions = name_conditions(compile_pattern(pattern, where), path.name, decimal_mark, where, {})
    if test is not None:
        conditions.setdefault("test", test)
    needs = ("time", "displacement") if current is not None or "current" in conditions else \
        ("time", "current", "displacement")
    _require_variables(layout, needs, where)
    used = [c for c in used_columns(layout) if c.field != "test"]
    kind = kind_of([c.field for c in used], kind, where)
    factors, units_found = _unit_factors(used, units, kind, where)
    conditions = _conditions_in_si(conditions, units, units_found, kind, where)
    data: dict[str, np.ndarray] = {}
    for c in used:
        arr = arrays[c.position]
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise LoopFormatError(f"{where}: variable {c.raw!r}, sample {i}: {float(arr[i])} is not finite")
        data[c.field] = arr * factors[c.field] if factors[c.field] != 1.0 else arr
    check_time(data["time"], slice(0, data["time"].shape[0]), f"{where} (sample numbers from 0)", 0)
    trace = _file_current(data, data["time"].shape[0], current, conditions, where)
    records = _build_records(data, None, trace, kind, current_tolerance, conditions,
                             {c.field: c.raw for c in used}, where, 0, units_found,
                             measured="current" in data and not _constant_column(data["current"]))
    return RecordSet(records, metadata={"source": where, "format": "mat", "units": dict(units_found)})


def _constant_column(values: np.ndarray) -> bool:
    """A scalar condition spread over the samples (no measured trace to keep)."""
    return bool(np.all(values == values[0]))
