"""HDF5 loop files (h5py): one group per record, SI, exact round trip.

Layout (documented in ``docs/formats.md``)::

    /                       attrs: format="mrid-loops", format_version=1, mrid_version, kind
    /<test>/                one group per record (name = test id, '/' replaced by '_')
        attrs: test, current [A or V], command_unit ("A" or "V"; absent: "A"), kind,
               order, units (JSON: field -> unit),
               frequency [Hz] and amplitude [rad|m] when known, metadata (JSON)
        time          float64 [s]                     attr units
        displacement  float64 [rad] or [m]            attr units
        load          float64 [N*m] or [N]            attr units
        velocity      float64 [rad/s] or [m/s]        attr units (only when measured)
        current_trace float64 [A or V]                attr units (the measured current, if any)

Readers accept ``torque``/``force`` (or any alias of the CSV reader) for ``load``
and convert a dataset's ``units`` attribute to SI, so files written by other tools
in this layout load too.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_path
from ..exceptions import LoopFormatError
from ..jsonsafe import json_safe
from ..limits import (
    attr_text,
    decoded_text,
    hdf5_array,
    hdf5_declared_within,
    hdf5_members,
    is_special,
    json_loads,
    regular_file,
)
from ._columns import canonical_field, si_factor
from .record import UNITS, LoopRecord, RecordSet

FORMAT_NAME = "mrid-loops"
FORMAT_VERSION = 1
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def is_hdf5(path: str | os.PathLike[str]) -> bool:
    """True when the file starts with the HDF5 signature (False for FIFOs and devices: never opened)."""
    if is_special(path):
        return False
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == HDF5_SIGNATURE
    except OSError:
        return False


def write_hdf5(records: RecordSet | Sequence[LoopRecord], path: str | os.PathLike[str], *,
               compression: str | None = None, compression_opts: int | None = None,
               attrs: dict[str, Any] | None = None) -> None:
    """Write records to an HDF5 file in mrid's layout, atomically.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Records of one kind.
    path : path-like
        Output file; replaced only once it is completely written.
    compression : {"gzip", "lzf", None}
        Dataset compression (with the shuffle filter); None for none.
    compression_opts : int, optional
        gzip level 0-9.
    attrs : dict, optional
        Extra file attributes (provenance, licence ...): str, int or float values.
    """
    import h5py

    from .. import __version__

    records = records if isinstance(records, RecordSet) else RecordSet(records)
    kind = records.kind
    units = UNITS[kind]
    dkw: dict[str, Any] = {}
    if compression is not None:
        dkw = {"compression": compression, "shuffle": True}
        if compression_opts is not None:
            dkw["compression_opts"] = compression_opts
    with atomic_path(path) as tmp, h5py.File(tmp, "w", track_order=True) as fh:
        fh.attrs["format"] = FORMAT_NAME
        fh.attrs["format_version"] = FORMAT_VERSION
        fh.attrs["mrid_version"] = __version__
        fh.attrs["kind"] = kind
        for key, value in (attrs or {}).items():
            fh.attrs[key] = value
        names: set[str] = set()
        for order, r in enumerate(records):
            name = r.test.replace("/", "_") or f"record{order}"
            if name in names or name == ".":
                name = f"{name}_{order}"
            names.add(name)
            g = fh.create_group(name, track_order=True)
            g.attrs["test"] = r.test
            g.attrs["current"] = r.current
            g.attrs["command_unit"] = r.command_unit
            g.attrs["kind"] = r.kind
            g.attrs["order"] = order
            if r.varying_command:
                g.attrs["varying_command"] = True
            if r.frequency is not None:
                g.attrs["frequency"] = r.frequency
            if r.amplitude is not None:
                g.attrs["amplitude"] = r.amplitude
            g.attrs["units"] = json.dumps({**units, "current": r.command_unit})
            meta = {k: v for k, v in r.metadata.items() if k not in ("source", "file")}
            g.attrs["metadata"] = json.dumps(json_safe(meta))
            for field in ("time", "displacement", "load", "velocity"):
                arr = getattr(r, field)
                if arr is None:
                    continue
                d = g.create_dataset(field, data=np.asarray(arr, dtype="<f8"), **dkw)
                d.attrs["units"] = units[field]
            if r.current_trace is not None:  # the measured current, when the record has it
                d = g.create_dataset("current_trace", data=np.asarray(r.current_trace, "<f8"), **dkw)
                d.attrs["units"] = r.command_unit


def _attr_str(value: Any, where: str) -> str:
    return attr_text(value, where, LoopFormatError)


def _attr_number(obj: Any, name: str, where: str, default: float | None = None) -> float:
    """A numeric attribute as float; a missing one gives ``default``, a non-number an error."""
    value = obj.attrs.get(name, default)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise LoopFormatError(f"{where}: attribute {name!r} is not a number "
                              f"({_attr_str(value, f'{where}@{name}')[:40]!r})") from None


def read_hdf5(path: str | os.PathLike[str], *, kind: str | None = None) -> RecordSet:
    """Read an HDF5 loop file written by :func:`write_hdf5` (or in its layout).

    Parameters
    ----------
    path : path-like
        The HDF5 file.
    kind : {"rotary", "linear"}, optional
        Expected kind; an error if the file holds the other.

    Returns
    -------
    RecordSet
        The records in the order they were written, SI units.

    Raises
    ------
    LoopFormatError
        Missing, empty or unreadable file, a group without time/displacement/load,
        datasets of different lengths, NaN/inf values, bad units.
    """
    path = Path(path)
    where = str(path)
    try:
        records = _read_records(path, where, kind)
    except (OSError, RuntimeError) as exc:  # h5py on a damaged file: a header or chunk that cannot be read
        raise LoopFormatError(f"{where}: damaged HDF5 file ({' '.join(str(exc).split())[:200]})") from None
    return RecordSet(records, metadata={"source": where, "format": "hdf5",
                                        "units": dict(UNITS[records[0].kind])})


def _read_records(path: Path, where: str, kind: str | None) -> list[LoopRecord]:
    import h5py

    records = []
    with _open(path, where) as fh, decoded_text(where, LoopFormatError):
        file_kind = _attr_str(fh.attrs.get("kind", ""), f"{where}:/@kind") or None
        groups = [(name, obj) for name, obj in hdf5_members(fh, where, LoopFormatError)
                  if isinstance(obj, h5py.Group)]
        if not groups:
            table = "mrid-parameter-table" in _attr_str(fh.attrs.get("header", ""), f"{where}:/@header")
            raise LoopFormatError(f"{where}: " + ("is a parameter table, not loops" if table
                                                  else "holds no record groups"))
        groups.sort(key=lambda item: _attr_number(item[1], "order", f"{where}:/{item[0]}", 0.0))
        for name, g in groups:
            records.append(_record(g, name, where, file_kind, kind))
    return records


def _open(path: Path, where: str) -> Any:
    """The HDF5 file, open for reading: the one place a loop HDF5 file is opened."""
    import h5py

    regular_file(path, LoopFormatError)  # before h5py opens it: a FIFO or device never blocks
    try:
        fh = h5py.File(path, "r")
    except OSError as exc:
        reason = str(exc).split("(", 1)[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise LoopFormatError(f"{where}: not a readable HDF5 file ({reason})") from None
    try:  # the whole file's declared numbers, before any dataset is read
        hdf5_declared_within(fh, where, LoopFormatError)
    except BaseException:
        fh.close()
        raise
    return fh


def _group_datasets(g: Any, rkind: str, gwhere: str) -> tuple[dict[str, Any], str]:
    """The time/displacement/load/velocity datasets of a group, and its kind."""
    import h5py

    datasets: dict[str, Any] = {}
    for dname, d in hdf5_members(g, gwhere, LoopFormatError):  # soft/external links refused
        if not isinstance(d, h5py.Dataset):
            continue
        field = "current" if dname == "current_trace" else canonical_field(dname)
        if field in ("torque", "force"):
            rkind = rkind or ("rotary" if field == "torque" else "linear")
            field = "load"
        if field in ("time", "displacement", "load", "velocity", "current"):
            datasets[field] = d
    return datasets, rkind


def _arrays_in_si(datasets: dict[str, Any], rkind: str, gwhere: str) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for field, d in datasets.items():
        arr = hdf5_array(d, f"{gwhere}/{field}", LoopFormatError)  # declared size checked first
        unit = d.attrs.get("units")
        factor = si_factor(field, _attr_str(unit, f"{gwhere}/{field}@units") if unit is not None else None, rkind,
                           f"{gwhere}/{field}")
        arrays[field] = arr * factor if factor != 1.0 else arr
    return arrays


def _conditions(g: Any, rkind: str, gwhere: str) -> dict[str, float]:
    """Frequency [Hz] and amplitude [SI] attributes of a group, when present."""
    opt = {a: _attr_number(g, a, gwhere) for a in ("frequency", "amplitude") if a in g.attrs}
    if "amplitude" in opt and "units" in g.attrs:
        units = json_loads(_attr_str(g.attrs["units"], f"{gwhere}@units"), f"{gwhere}: attribute 'units'",
                           LoopFormatError)
        if not isinstance(units, dict):
            raise LoopFormatError(f"{gwhere}: attribute 'units' is not a JSON object")
        unit = units.get("amplitude")
        opt["amplitude"] *= si_factor("amplitude", unit, rkind, f"{gwhere}@amplitude")
    return opt


def _record(g: Any, name: str, where: str, file_kind: str | None, kind: str | None) -> LoopRecord:
    """One record group as a LoopRecord in SI."""
    gwhere = f"{where}:/{name}"
    datasets, rkind = _group_datasets(g, _attr_str(g.attrs.get("kind", file_kind or ""), f"{gwhere}@kind"), gwhere)
    if not rkind:
        raise LoopFormatError(f"{gwhere}: kind unknown (no 'kind' attribute and no "
                              "torque/force dataset)")
    if rkind not in UNITS:
        raise LoopFormatError(f"{gwhere}: kind must be 'rotary' or 'linear', got {rkind!r}")
    if kind is not None and rkind != kind:
        raise LoopFormatError(f"{gwhere}: kind {kind!r} asked for, file holds {rkind!r}")
    missing = [f for f in ("time", "displacement", "load") if f not in datasets]
    if missing:
        raise LoopFormatError(f"{gwhere}: missing dataset {', '.join(missing)}")
    arrays = _arrays_in_si(datasets, rkind, gwhere)
    meta: dict[str, Any] = {}
    if "metadata" in g.attrs:
        meta = json_loads(_attr_str(g.attrs["metadata"], f"{gwhere}@metadata"),
                          f"{gwhere}: attribute 'metadata'", LoopFormatError)
        if not isinstance(meta, dict):
            raise LoopFormatError(f"{gwhere}: attribute 'metadata' is not a JSON object")
    meta.update(source=gwhere, file=where)
    if "current" not in g.attrs:
        raise LoopFormatError(f"{gwhere}: missing attribute 'current'")
    command_unit = _attr_str(g.attrs.get("command_unit", "A"), f"{gwhere}@command_unit")
    if command_unit not in ("A", "V"):
        raise LoopFormatError(f"{gwhere}: attribute 'command_unit' must be 'A' or 'V', got {command_unit!r}")
    return LoopRecord(
        command_unit=command_unit,
        time=arrays["time"], displacement=arrays["displacement"], load=arrays["load"],
        velocity=arrays.get("velocity"), current=_attr_number(g, "current", gwhere),
        current_trace=arrays.get("current"),
        varying_command=bool(g.attrs.get("varying_command", False)),
        kind=rkind,  # type: ignore[arg-type]
        test=_attr_str(g.attrs.get("test", name), f"{gwhere}@test"), metadata=meta, **_conditions(g, rkind, gwhere))
