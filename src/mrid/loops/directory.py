"""Folders of loop files: one file per test, per current or per run, headed or not.

Every file of the folder whose name matches ``pattern`` is read by
:func:`mrid.loops.csv_io.read_csv` (a ``.mat`` file by :func:`mrid.loops.mat_io.read_mat`;
separator, decimal mark and header detected)
and the record sets are joined (:func:`mrid.loops.combine.combine_sets`).  Real
rigs often write headerless, whitespace-separated files and encode the conditions
in the name, e.g. ``25mm0x25Hz0x75A.txt`` (25 mm, 0.25 Hz, 0.75 A, with ``x`` for
the decimal point).  Options:

``pattern``
    A regular expression matched against the whole file name, with named groups
    among ``current``, ``amplitude``, ``frequency`` and ``test``.  Files that do not
    match are skipped; by default every file not starting with a dot, except
    README/LICENSE-like files.  Without a ``test`` group (and no test column) the
    test id is the file name without its suffix.
``decimal_mark``
    The character(s) standing for the decimal point in the captured numbers; each
    occurrence is replaced by ``.`` before conversion (``"x"``: ``0x25`` -> 0.25).
``columns``
    The files' columns in order, as names of the CSV reader (``time``,
    ``displacement``, ``velocity``, ``torque`` or ``force``, ``current`` ...);
    ``skip`` or ``_`` ignores a column.  Required for headerless files.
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

from ..exceptions import LoopFormatError
from .combine import combine_sets
from .csv_io import read_csv
from .filenames import DEFAULT_PATTERN, compile_pattern
from .layout import parse_columns
from .mat_io import is_mat, read_mat
from .record import RecordSet

#: files a default folder scan leaves out (documentation next to the data)
_NOT_DATA = re.compile(r"(readme|licen[cs]e|notice|changelog|copying)(\..*)?|.*\.(md|rst|json|"
                       r"ya?ml|pdf|png|jpe?g|svg|html?|py|ipynb)", re.IGNORECASE)


def _check_columns(columns: str | Sequence[str] | None, kind: str | None, where: str) -> None:
    """Refuse a columns option without time, displacement or exactly one load field."""
    if columns is None:
        return
    fields = parse_columns(columns, where)
    if "time" not in fields or "displacement" not in fields:
        raise LoopFormatError(f"{where}: columns option must name time and displacement")
    loads = [f for f in fields if f in ("torque", "force")]
    if len(loads) != 1:
        raise LoopFormatError(f"{where}: columns option must name one of torque or force")
    found = "rotary" if loads[0] == "torque" else "linear"
    if kind is not None and kind != found:
        raise LoopFormatError(f"{where}: kind {kind!r} asked for, but the columns give "
                              f"{loads[0]} ({found})")


def _matching_files(folder: Path, regex: re.Pattern[str], default: bool) -> list[Path]:
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and not p.name.startswith(".") and regex.fullmatch(p.name)
                   and not (default and _NOT_DATA.fullmatch(p.name)))
    if not files:
        raise LoopFormatError(f"{folder}: no file matches pattern {regex.pattern!r}")
    return files


def data_files(path: str | os.PathLike[str], pattern: str | None = None) -> list[Path]:
    """The files :func:`read_directory` reads from the folder ``path`` with ``pattern``, by name.

    Only these: not subfolders, hidden files or (without a pattern) README-like files,
    so a checksum of a device folder reads what the fit reads and no more.

    Raises
    ------
    LoopFormatError
        Not a folder, a refused pattern, or no file matching.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise LoopFormatError(f"{folder}: no such directory")
    return _matching_files(folder, compile_pattern(pattern, str(folder)), pattern is None)


def _check_current_source(regex: re.Pattern[str], columns: str | Sequence[str] | None,
                          where: str) -> None:
    if columns is not None and "current" not in regex.groupindex \
            and "current" not in parse_columns(columns, where):
        raise LoopFormatError(f"{where}: the current is unknown: give the pattern a "
                              "(?P<current>...) group or the files a current column")


def read_directory(path: str | os.PathLike[str], *, pattern: str | None = None,
                   columns: str | Sequence[str] | None = None,
                   units: str | Mapping[str, str] | None = None, kind: str | None = None,
                   decimal_mark: str = ".", **text_options: Any) -> RecordSet:
    """Read every file of a folder whose name matches ``pattern``.

    Parameters
    ----------
    path : path-like
        The folder.
    pattern : str, optional
        Regular expression matched against each whole file name, with named groups
        ``current`` [A], ``amplitude`` [displacement unit], ``frequency`` [Hz],
        ``test``.  Default: every data file not starting with a dot, test id = stem.
    columns : str or sequence of str, optional
        Column names in file order, e.g. ``"time,displacement,velocity,force"``;
        required for headerless files, else the header is read.
    units : str or mapping, optional
        ``"displacement=mm,velocity=mm/s,force=N"``; SI for columns not named.
    kind : {"rotary", "linear"}, optional
        Expected kind; by default from the load column (torque or force).
    decimal_mark : str
        Stands for the decimal point in captured numbers (``"x"`` for ``0x25``).
    **text_options
        ``sep``, ``decimal``, ``rename``, ``current_tolerance`` of
        :func:`mrid.loops.csv_io.read_csv`.

    Returns
    -------
    RecordSet
        The records of every matching file, files sorted by name, SI units.

    Raises
    ------
    LoopFormatError
        Not a folder, no file matching, bad options, any file refused by the text
        reader (its message names the file), files of different kinds or units.
    """
    folder = Path(path)
    where = str(folder)
    if not folder.is_dir():
        raise LoopFormatError(f"{where}: no such directory")
    _check_columns(columns, kind, where)
    regex = compile_pattern(pattern, where)
    _check_current_source(regex, columns, where)
    files = _matching_files(folder, regex, pattern is None)
    options = dict(text_options, columns=columns, units=units, kind=kind,
                   pattern=regex.pattern, decimal_mark=decimal_mark)
    sets = []
    for file in files:
        test = None if "test" in regex.groupindex else file.stem
        if is_mat(file):  # a folder of MATLAB files: the same options but the text ones
            sets.append(read_mat(file, test=test, **{k: v for k, v in options.items()
                                                     if k not in ("sep", "decimal")}))
        else:
            sets.append(read_csv(file, test=test, **options))
    records = sets[0] if len(sets) == 1 else combine_sets(sets)
    return RecordSet(list(records), metadata={
        **records.metadata, "source": where, "format": "directory",
        "options": {"pattern": regex.pattern, "columns": columns if isinstance(columns, str) or
                    columns is None else ",".join(columns), "units": units,
                    "decimal_mark": decimal_mark, "kind": records.kind}})


__all__ = ["DEFAULT_PATTERN", "read_directory"]
