"""Several record sets read together (``mrid ceq a.csv b.csv``, a folder of headed files).

Convention: sets read together must be of one kind and agree on the unit of every
field they both give as written in the text files (``displacement[deg]`` in one file
and ``displacement[rad]`` or no unit in another is refused; HDF5 files store SI): one rig exports one way,
and a disagreement is most often a header that lost its unit.  Test ids that
collide across files are prefixed with the file's stem (``run_a/0.5A``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..exceptions import InputError, LoopFormatError
from ..units import dimension_of, to_si
from .record import LOAD_NAME, RecordSet


def _factor(unit: str) -> float | str:
    """SI factor of a unit (``deg`` and ``°`` agree), the text itself when unknown."""
    try:
        return to_si(unit, dimension_of(unit))
    except InputError:
        return unit


def _check_agree(sets: Sequence[RecordSet]) -> None:
    first = sets[0]
    source = first.metadata.get("source", "input 1")
    for other in sets[1:]:
        osource = other.metadata.get("source", "another input")
        if other.kind != first.kind:
            raise LoopFormatError(
                f"{osource}: mixed kinds across files: {source} is {first.kind} "
                f"({LOAD_NAME[first.kind]}), {osource} is {other.kind} ({LOAD_NAME[other.kind]})")
        if {first.metadata.get("format"), other.metadata.get("format")} - {"csv", "directory", "mat"}:
            continue  # HDF5 stores SI: its units say nothing about how a rig exported
        units_a = first.metadata.get("units") or {}
        units_b = other.metadata.get("units") or {}
        for field in sorted(set(units_a) & set(units_b)):
            if _factor(units_a[field]) != _factor(units_b[field]):
                raise LoopFormatError(
                    f"{osource}: units disagree across files: {field} is in {units_b[field]!r} "
                    f"here but in {units_a[field]!r} in {source}; write one unit in both "
                    "headers (or --units for headers without one)")


def combine_sets(sets: Sequence[RecordSet]) -> RecordSet:
    """One record set from several, in order; kinds and units must agree."""
    _check_agree(sets)
    tests = [r.test for s in sets for r in s]
    collide = len(set(tests)) != len(tests)
    records = []
    for s in sets:
        stem = Path(str(s.metadata.get("source", "input"))).stem
        records += [r.with_(test=f"{stem}/{r.test}") if collide else r for r in s]
    sources = [s.metadata.get("source") for s in sets]
    return RecordSet(records, metadata={"source": ", ".join(map(str, sources)),
                                        "format": "several", "inputs": sources,
                                        "units": dict(sets[0].metadata.get("units") or {})})
