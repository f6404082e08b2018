"""One entry point for loop files: :func:`read_loops` reads CSV, HDF5, MATLAB or folders, one or many."""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..exceptions import LoopFormatError
from ..limits import regular_file
from .combine import combine_sets
from .csv_io import read_csv
from .directory import read_directory
from .hdf5_io import is_hdf5, read_hdf5
from .mat_io import is_mat, read_mat
from .record import RecordSet

#: options of a delimited text file (also passed on by a folder of headed files)
TEXT_OPTIONS = {"kind", "units", "sep", "decimal", "columns", "rename", "current",
                "current_tolerance", "pattern", "decimal_mark", "command"}
#: options of every format, applied after reading (``flip``: negate force/torque or displacement)
COMMON_OPTIONS = {"flip"}
#: options each format accepts (``test``: the record's test id, a manifest's)
_OPTIONS = {
    "csv": TEXT_OPTIONS | {"test"},
    "hdf5": {"kind"},
    "mat": (TEXT_OPTIONS - {"sep", "decimal"}) | {"test"},
    "directory": TEXT_OPTIONS - {"current"},
}
_ALL = set().union(*_OPTIONS.values()) | COMMON_OPTIONS | {"manifest"}
#: what ``flip`` may name
FLIP_CHANNELS = ("force", "torque", "load", "displacement")
_HDF5_SUFFIXES = {".h5", ".hdf5", ".hdf", ".he5"}
_WHAT = {"csv": "a CSV file", "hdf5": "an HDF5 file", "mat": "a MATLAB file", "directory": "a directory"}


def loop_format(path: str | os.PathLike[str]) -> str:
    """``"directory"``, ``"mat"`` (``.mat`` or a MATLAB header), ``"hdf5"`` (by suffix or
    signature) or ``"csv"``."""
    p = Path(path)
    if p.is_dir():
        return "directory"
    if is_mat(p):
        return "mat"
    if p.suffix.lower() in _HDF5_SUFFIXES or is_hdf5(p):
        return "hdf5"
    return "csv"


def expand_paths(paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Paths as given, a glob pattern (``run_*.csv``) replaced by its sorted matches.

    Raises
    ------
    LoopFormatError
        No path, a path that does not exist, a pattern that matches nothing.
    """
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not items:
        raise LoopFormatError("no loop file given")
    out: list[Path] = []
    for item in items:
        text = os.fspath(item)
        if not text.strip():  # Path("") is ".": an empty argument must not read the current folder
            raise LoopFormatError(f"{text!r}: an empty path names no file or folder")
        if Path(text).exists() or not glob.has_magic(text):
            if not Path(text).exists():
                raise LoopFormatError(f"{text}: no such file or directory")
            out.append(Path(text))
            continue
        matches = sorted(glob.glob(text))
        if not matches:
            raise LoopFormatError(f"{text}: no file matches this pattern")
        out.extend(Path(m) for m in matches)
    return out


def parse_flip(flip: str | Sequence[str] | None, where: str) -> tuple[str, ...]:
    """``"force"``, ``"displacement"``, ``"force,displacement"`` -> the channels to negate."""
    if flip is None:
        return ()
    items = flip.split(",") if isinstance(flip, str) else [i for f in flip for i in str(f).split(",")]
    out = []
    for item in (i.strip().lower() for i in items):
        if not item or item == "none":
            continue
        if item not in FLIP_CHANNELS:
            raise LoopFormatError(f"{where}: --flip {item!r}: expected force (torque, load) or displacement")
        out.append("load" if item in ("force", "torque") else item)
    return tuple(dict.fromkeys(out))


def flip_channels(records: RecordSet, flip: str | Sequence[str] | None) -> RecordSet:
    """Records with the load and/or the displacement (and its velocity) negated.

    A load cell or a displacement sensor mounted the other way round gives loops traversed
    clockwise (negative energy per cycle); flipping one channel restores the convention.
    """
    channels = parse_flip(flip, str(records.metadata.get("source", "loops")))
    if not channels:
        return records
    out = []
    for r in records:
        changes: dict[str, Any] = {}
        if "load" in channels:
            changes["load"] = -r.load
        if "displacement" in channels:
            changes["displacement"] = -r.displacement
            if r.velocity is not None:
                changes["velocity"] = -r.velocity
        out.append(r.with_(metadata={**r.metadata, "flipped": list(channels)}, **changes))
    return RecordSet(out, {**records.metadata, "flipped": list(channels)})


def _read_one(p: Path, options: dict[str, Any]) -> RecordSet:
    options = dict(options)
    flip = options.pop("flip", None)
    return flip_channels(_read_format(p, options), flip)


def _read_format(p: Path, options: dict[str, Any]) -> RecordSet:
    if not p.is_dir():
        regular_file(p, LoopFormatError)  # before sniffing: a FIFO or device would block or stream forever
    fmt = loop_format(p)
    wrong = set(options) - _OPTIONS[fmt]
    if wrong:
        raise LoopFormatError(f"{p}: option(s) {', '.join(sorted(wrong))} do not apply to "
                              f"{_WHAT[fmt]} (accepted: {', '.join(sorted(_OPTIONS[fmt]))})")
    if fmt == "directory":
        return read_directory(p, **options)
    if fmt == "hdf5":
        return read_hdf5(p, **options)
    if fmt == "mat":
        return read_mat(p, **options)
    return read_csv(p, **options)


def read_loops(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
               **options: Any) -> RecordSet:
    """Read loop records from CSV files, HDF5 files or folders, one or several.

    Parameters
    ----------
    path : path-like or sequence of path-like
        Delimited text files (:func:`mrid.loops.csv_io.read_csv`), HDF5 files in
        mrid's layout (:func:`mrid.loops.hdf5_io.read_hdf5`, recognised by suffix or
        signature), MATLAB files (:func:`mrid.loops.mat_io.read_mat`), folders
        (:func:`mrid.loops.directory.read_directory`), or glob
        patterns (``"run_*.csv"``).  Several inputs become one record set.
    **options
        ``kind`` (all formats); for text files and folders ``units``, ``sep``,
        ``decimal``, ``columns``, ``rename``, ``current_tolerance``, ``pattern``,
        ``decimal_mark``; ``current`` [A] (one text file without a current column);
        ``flip`` (``"force"``, ``"displacement"``: negate that channel, every format);
        ``manifest`` (a CSV or spreadsheet listing files and their conditions,
        :mod:`mrid.loops.manifest`; ``path`` may then be empty).  Options set to None
        are ignored.

    Returns
    -------
    RecordSet
        Records in SI units, in input order.

    Raises
    ------
    LoopFormatError
        A path that does not exist, an invalid file (see the readers), an option
        that does not apply to the format, inputs of different kinds or units.
    TypeError
        An unknown option name.
    """
    unknown = set(options) - _ALL
    if unknown:
        raise TypeError(f"read_loops() got unexpected option(s) {', '.join(sorted(unknown))}")
    options = {k: v for k, v in options.items() if v is not None}
    manifest = options.pop("manifest", None)
    given = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    if manifest is not None:
        from .manifest import read_manifest_loops

        if "current" in options:
            raise LoopFormatError(f"{manifest}: give the current in the manifest, not as --current")
        listed = read_manifest_loops(manifest, _read_one, combine_sets, loop_format, **options)
        return listed if not given else combine_sets([listed, read_loops(given, **options)])
    paths = expand_paths(path)
    if len(paths) > 1 and "current" in options:
        raise LoopFormatError(f"{paths[0]}: the current option applies to one file, "
                              f"{len(paths)} given (use --pattern with a (?P<current>...) group)")
    sets = [_read_one(p, options) for p in paths]
    return sets[0] if len(sets) == 1 else combine_sets(sets)


def write_loops(records: RecordSet, path: str | os.PathLike[str], **options: Any) -> None:
    """Write records as CSV or HDF5, chosen by the suffix of ``path`` (atomic)."""
    from .csv_io import write_csv
    from .hdf5_io import write_hdf5

    if Path(path).suffix.lower() in _HDF5_SUFFIXES:
        write_hdf5(records, path, **options)
    else:
        write_csv(records, path, **options)
