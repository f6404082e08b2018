"""Which column of a loop file is which field: the header, or ``--columns`` / ``--rename``.

One layout is a list of :class:`mrid.loops.headers.Column`, one per column of the
file, in file order; ``field`` None means the column is ignored.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

from ..exceptions import LoopFormatError
from ._columns import LOAD_FIELD_KIND, canonical_field
from .dialect import Dialect
from .headers import Column, map_header, missing_fields_error, parse_header, split_unit

log = logging.getLogger("mrid")

SKIP_NAMES = ("skip", "_", "-")


def parse_columns(columns: str | Sequence[str], where: str) -> list[str | None]:
    """Parse ``"time,skip,current,displacement,torque"`` into fields (None = skip)."""
    items = columns.split(",") if isinstance(columns, str) else list(columns)
    out: list[str | None] = []
    for raw in items:
        raw = raw.strip()
        if raw.lower() in SKIP_NAMES:
            out.append(None)
            continue
        field = canonical_field(raw)
        if field is None or field == "load":
            raise LoopFormatError(f"{where}: columns option: unknown column {raw!r} (accepted: "
                                  "time, current, displacement, torque, force, velocity, "
                                  "frequency, amplitude, test, or skip)")
        if field in out:
            raise LoopFormatError(f"{where}: columns option gives {field} twice")
        out.append(field)
    return out


def parse_rename(rename: str | Sequence[str] | Mapping[str, str] | None,
                 where: str) -> dict[str, str]:
    """``["Motor torque=torque[N*m]"]`` (or a mapping) -> {old header (lower): new header}."""
    if rename is None:
        return {}
    if isinstance(rename, Mapping):
        pairs = list(rename.items())
    else:
        pairs = []
        for item in [rename] if isinstance(rename, str) else rename:
            old, sep, new = item.rpartition("=")
            if not sep or not old.strip() or not new.strip():
                raise LoopFormatError(f"{where}: --rename {item!r} is not 'old=new'")
            pairs.append((old, new))
    return {old.strip().lower(): new.strip() for old, new in pairs}


def _from_option(dialect: Dialect, fields: list[str | None], where: str) -> list[Column]:
    if len(fields) != len(dialect.first_fields):
        raise LoopFormatError(
            f"{where}: line {dialect.header_line + 1}: has {len(dialect.first_fields)} columns, "
            f"the columns option gives {len(fields)} ({','.join(f or 'skip' for f in fields)})")
    heads = dialect.first_fields if dialect.has_header else [""] * len(fields)
    out = []
    for i, (field, head) in enumerate(zip(fields, heads, strict=True)):
        unit = split_unit(head)[1] if field is not None and dialect.has_header else None
        out.append(Column(i, head.strip() or field or f"column {i + 1}", field, unit))
    return out


def _renamed(headers: list[str], rename: dict[str, str], where: str) -> list[str]:
    lowered = [h.strip().lower() for h in headers]
    for old in rename:
        if old not in lowered:
            raise LoopFormatError(f"{where}: --rename: no column {old!r} in the header "
                                  f"(found {', '.join(map(repr, headers))})")
    return [rename.get(low, h) for h, low in zip(headers, lowered, strict=True)]


def file_layout(dialect: Dialect, where: str, *, columns: str | Sequence[str] | None = None,
                rename: Mapping[str, str] | None = None) -> list[Column]:
    """The columns of a file from its header, or from the columns option.

    Raises
    ------
    LoopFormatError
        A headerless file without the columns option, a column count that disagrees
        with the option, an ambiguous header, a ``--rename`` of a missing column.
    """
    if columns is not None:
        layout = _from_option(dialect, parse_columns(columns, where), where)
    elif not dialect.has_header:
        raise LoopFormatError(f"{where}: line {dialect.header_line + 1}: no header line (all "
                              "numbers): a headerless file needs the columns option, e.g. "
                              "--columns time,current,displacement,torque")
    else:
        headers = _renamed(dialect.first_fields, dict(rename or {}), where)
        layout = map_header(headers, where)
    ignored = [c.label() for c in layout if c.field is None]
    if ignored:
        log.info("%s: ignored column(s) %s", where, ", ".join(ignored))
    return layout


def require_fields(layout: Sequence[Column], required: Sequence[str], where: str,
                   line: int) -> None:
    """Raise the header error when a required field has no column."""
    fields = {c.field for c in layout}
    missing = [f for f in required if f not in fields]
    loads = [f for f in LOAD_FIELD_KIND if f in fields]
    if not loads:
        missing.append("torque or force")
    if missing == ["current"]:
        raise LoopFormatError(f"{where}: missing column current; give --current I [A] (one file) "
                              "or a --pattern with a (?P<current>...) group for the file names")
    if missing:
        raise missing_fields_error(where, line, layout, missing)


def kind_of(fields: Sequence[str | None], kind: str | None, where: str) -> str:
    """Record kind from the load field (torque: rotary, force: linear), checked against ``kind``."""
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


def used_columns(layout: Sequence[Column]) -> list[Column]:
    """The columns that give a field, in file order."""
    return [c for c in layout if c.field is not None]


__all__ = ["file_layout", "kind_of", "parse_columns", "parse_header", "parse_rename",
           "require_fields", "used_columns"]
