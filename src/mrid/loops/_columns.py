"""The one rename map from raw column names to mrid's canonical fields, and unit factors.

Every reader (CSV, HDF5, directory importer) maps raw names through
:data:`ALIASES` and converts units through :func:`si_factor`, so a name or unit
accepted by one format is accepted by all.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from ..exceptions import LoopFormatError, UnitError
from ..units import UNITS as UNIT_TABLE
from ..units import display_unit, normalise_unit, refuse_mega, to_si

#: canonical fields of a loop file
FIELDS = ("time", "current", "displacement", "torque", "force", "velocity",
          "test", "frequency", "amplitude")

#: raw (normalised) name -> canonical field: THE rename map of every loop reader
ALIASES: dict[str, str] = {
    # time [s]
    "time": "time", "t": "time", "times": "time", "time_s": "time", "timestamp": "time",
    # coil current [A]
    "current": "current", "i": "current", "coil_current": "current", "curr": "current",
    "amps": "current", "i_coil": "current", "coil": "current",
    # a command voltage [V] sits in the current field (its unit says which; see VOLTAGE_NAMES)
    "voltage": "current", "volt": "current", "volts": "current", "command": "current",
    "command_voltage": "current", "coil_voltage": "current",
    # displacement [rad] or [m]
    "displacement": "displacement", "disp": "displacement", "d": "displacement", "dist": "displacement",
    "distance": "displacement", "angle": "displacement",
    "position": "displacement", "pos": "displacement", "x": "displacement",
    "theta": "displacement", "phi": "displacement", "rotation": "displacement",
    "stroke": "displacement", "angular_position": "displacement", "deflection": "displacement",
    # load
    "torque": "torque", "moment": "torque", "tq": "torque",
    "force": "force", "forc": "force", "load_force": "force", "damper_force": "force",
    # velocity [rad/s] or [m/s]
    "velocity": "velocity", "vel": "velocity", "v": "velocity", "speed": "velocity",
    "angular_velocity": "velocity", "omega": "velocity",
    # test conditions
    "test": "test", "test_id": "test", "run": "test", "record": "test",
    "frequency": "frequency", "freq": "frequency",
    "amplitude": "amplitude", "amp": "amplitude",
    # mrid's own HDF5 name of the load dataset
    "load": "load",
}

#: the fields whose column name says the record's kind
LOAD_FIELD_KIND = {"torque": "rotary", "force": "linear"}


#: single-letter symbols read case-sensitively, before :data:`ALIASES` (``t`` is time, ``T`` torque)
SYMBOLS: dict[str, str] = {"T": "torque", "M": "torque", "F": "force", "Y": "current"}

#: names of the current field that say it is a command voltage: in [V] when no unit is given
VOLTAGE_NAMES = frozenset({"voltage", "volt", "volts", "command_voltage", "coil_voltage", "y"})


def normalise_name(raw: str) -> str:
    """Lower-case, trim, and write spaces/hyphens/dots as underscores."""
    return re.sub(r"[\s\-.]+", "_", str(raw).strip().lower()).strip("_")


def canonical_field(raw: str) -> str | None:
    """Canonical field of a raw column name (without its unit), None if unknown."""
    if str(raw).strip() in SYMBOLS:
        return SYMBOLS[str(raw).strip()]
    return ALIASES.get(normalise_name(raw))


def dimensions(field: str, kind: str) -> tuple[str, ...]:
    """Dimensions (keys of :data:`mrid.units.UNITS`) a field may have for a record kind."""
    rotary = kind == "rotary"
    return {
        "time": ("time",),
        "current": ("current", "voltage"),
        "displacement": ("angle",) if rotary else ("length",),
        "amplitude": ("angle",) if rotary else ("length",),
        "velocity": ("angular_velocity",) if rotary else ("linear_velocity",),
        "torque": ("torque",),
        "force": ("force",),
        "load": ("torque",) if rotary else ("force",),
        "frequency": ("frequency",),
    }[field]


def si_factor(field: str, unit: str | None, kind: str, where: str) -> float:
    """Factor converting ``field`` given in ``unit`` to SI, with a message naming ``where``.

    Parameters
    ----------
    field : str
        Canonical field (``"displacement"``, ``"torque"``, ...).
    unit : str or None
        Unit as written (``"deg"``, ``"mm/s"``); None means SI.
    kind : {"rotary", "linear"}
        Record kind, which fixes whether displacements are angles or lengths.
    where : str
        File and column, for the error message.

    Raises
    ------
    LoopFormatError
        If the unit is unknown or belongs to the other kind (mixed units).
    """
    if unit is None:
        return 1.0
    try:
        refuse_mega(unit)
    except UnitError as exc:
        raise LoopFormatError(f"{where}: {exc}") from None
    try:
        return to_si(unit, dimensions(field, kind))
    except UnitError:
        other = "linear" if kind == "rotary" else "rotary"
        try:
            to_si(unit, dimensions(field, other))
        except (UnitError, KeyError):
            pass
        else:
            load = "torque" if kind == "rotary" else "force"
            raise LoopFormatError(
                f"{where}: mixed units: {field} in {unit!r} is a {other} unit but the load is "
                f"{load} (a {kind} record)") from None
        accepted = ", ".join(sorted({display_unit(u) for d in dimensions(field, kind) for u in UNIT_TABLE[d]}))
        raise LoopFormatError(
            f"{where}: unit {unit!r} does not fit {field} of a {kind} record "
            f"(accepted: {accepted})") from None


def parse_units_option(units: str | Mapping[str, str] | None, where: str) -> dict[str, str]:
    """Parse ``"displacement=mm,velocity=mm/s,force=N"`` (or a mapping) into field -> unit."""
    if units is None:
        return {}
    if isinstance(units, str):
        items: list[tuple[str, str]] = []
        for part in units.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise LoopFormatError(f"{where}: units option {part!r} is not 'column=unit'")
            name, unit = part.split("=", 1)
            items.append((name, unit.strip()))
    else:
        items = list(units.items())
    out: dict[str, str] = {}
    for name, unit in items:
        field = canonical_field(name)
        if field is None or field == "test":
            raise LoopFormatError(f"{where}: units option names unknown column {name!r}")
        normalise_unit(unit)
        out[field] = unit
    return out
