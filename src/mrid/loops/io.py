"""One entry point for loop files: :func:`read_loops` dispatches on CSV, HDF5 or folder."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..exceptions import LoopFormatError
from ..limits import regular_file
from .csv_io import read_csv
from .directory import read_directory
from .hdf5_io import is_hdf5, read_hdf5
from .record import RecordSet

#: options each format accepts
_OPTIONS = {
    "csv": {"kind", "units"},
    "hdf5": {"kind"},
    "directory": {"pattern", "columns", "units", "kind", "decimal_mark"},
}
_ALL = set().union(*_OPTIONS.values())
_HDF5_SUFFIXES = {".h5", ".hdf5", ".hdf", ".he5"}


def loop_format(path: str | os.PathLike[str]) -> str:
    """``"directory"``, ``"hdf5"`` (by suffix or signature) or ``"csv"``."""
    p = Path(path)
    if p.is_dir():
        return "directory"
    if p.suffix.lower() in _HDF5_SUFFIXES or is_hdf5(p):
        return "hdf5"
    return "csv"


def read_loops(path: str | os.PathLike[str], **options: Any) -> RecordSet:
    """Read loop records from a CSV file, an HDF5 file or a folder of text files.

    Parameters
    ----------
    path : path-like
        A long-format CSV file (:func:`mrid.loops.csv_io.read_csv`), an HDF5 file
        in mrid's layout (:func:`mrid.loops.hdf5_io.read_hdf5`, recognised by its
        suffix or signature), or a folder (:func:`mrid.loops.directory.read_directory`).
    **options
        ``kind`` (all formats); ``units`` (CSV defaults for columns without
        ``[unit]``, directory units); ``pattern``, ``columns``, ``decimal_mark``
        (directories).  Options set to None are ignored.

    Returns
    -------
    RecordSet
        Records in SI units.

    Raises
    ------
    LoopFormatError
        The path does not exist, or the file is invalid (see the readers); an option
        that does not apply to the format.
    TypeError
        An unknown option name.
    """
    unknown = set(options) - _ALL
    if unknown:
        raise TypeError(f"read_loops() got unexpected option(s) {', '.join(sorted(unknown))}")
    options = {k: v for k, v in options.items() if v is not None}
    p = Path(path)
    if not p.exists():
        raise LoopFormatError(f"{p}: no such file or directory")
    if not p.is_dir():
        regular_file(p, LoopFormatError)  # a FIFO or device would block or stream forever
    fmt = loop_format(p)
    wrong = set(options) - _OPTIONS[fmt]
    if wrong:
        what = {"csv": "a CSV file", "hdf5": "an HDF5 file", "directory": "a directory"}[fmt]
        raise LoopFormatError(f"{p}: option(s) {', '.join(sorted(wrong))} do not apply to "
                              f"{what} (accepted: {', '.join(sorted(_OPTIONS[fmt]))})")
    if fmt == "directory":
        return read_directory(p, **options)
    if fmt == "hdf5":
        return read_hdf5(p, **options)
    return read_csv(p, **options)


def write_loops(records: RecordSet, path: str | os.PathLike[str], **options: Any) -> None:
    """Write records as CSV or HDF5, chosen by the suffix of ``path`` (atomic)."""
    from .csv_io import write_csv
    from .hdf5_io import write_hdf5

    if Path(path).suffix.lower() in _HDF5_SUFFIXES:
        write_hdf5(records, path, **options)
    else:
        write_csv(records, path, **options)
