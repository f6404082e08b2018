"""Unit strings at the input/output boundary; everything inside mrid is SI.

Column headers may carry a unit in square brackets, ``displacement[deg]``,
``force[kN]``, ``torque[N*mm]``.  :func:`split_header` separates name and unit and
:func:`to_si` gives the factor that converts a value in that unit to SI
(s, A, m or rad, m/s or rad/s, N, N*m).

Units are grouped by dimension so that a unit that does not fit its quantity
(``force[deg]``) is rejected rather than silently scaled.
"""

from __future__ import annotations

import math
import re
from typing import Any

from .exceptions import UnitError

#: radians per degree: multiply an angle in deg by this for rad
RAD_PER_DEG = math.pi / 180.0
#: degrees per radian: multiply an angle in rad by this for deg
DEG_PER_RAD = 180.0 / math.pi

#: SI unit of each quantity, by device kind: the one map that records, damping and
#: parameter tables, fits, figures and reports read
KIND_UNITS: dict[str, dict[str, str]] = {
    "rotary": {"time": "s", "displacement": "rad", "velocity": "rad/s", "load": "N*m",
               "current": "A", "frequency": "Hz", "amplitude": "rad", "energy": "J",
               "stiffness": "N*m/rad", "damping": "N*m*s/rad"},
    "linear": {"time": "s", "displacement": "m", "velocity": "m/s", "load": "N",
               "current": "A", "frequency": "Hz", "amplitude": "m", "energy": "J",
               "stiffness": "N/m", "damping": "N*s/m"},
}
#: name of the load, by device kind
LOAD_NAME: dict[str, str] = {"rotary": "torque", "linear": "force"}

#: dimension -> {normalised unit: factor to SI}
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0},
    "current": {"a": 1.0, "ma": 1e-3},
    "voltage": {"v": 1.0, "mv": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6, "in": 0.0254},
    "angle": {"rad": 1.0, "mrad": 1e-3, "deg": RAD_PER_DEG, "°": RAD_PER_DEG, "rev": 2 * math.pi},
    "linear_velocity": {"m/s": 1.0, "mm/s": 1e-3, "cm/s": 1e-2, "in/s": 0.0254},
    "angular_velocity": {
        "rad/s": 1.0,
        "deg/s": RAD_PER_DEG,
        "rpm": 2 * math.pi / 60.0,
        "rev/s": 2 * math.pi,
    },
    "force": {"n": 1.0, "kn": 1e3, "mn": 1e-3, "kgf": 9.80665, "lbf": 4.4482216152605},
    "torque": {"n*m": 1.0, "n*mm": 1e-3, "kn*m": 1e3, "n*cm": 1e-2, "mn*m": 1e-3},
    "frequency": {"hz": 1.0, "khz": 1e3},
}


#: normalised unit -> as printed (``ma`` -> ``mA``); units not listed print as they are
_DISPLAY: dict[str, str] = {
    "a": "A", "ma": "mA", "v": "V", "mv": "mV", "n": "N", "kn": "kN", "mn": "mN",
    "n*m": "N*m", "n*mm": "N*mm", "kn*m": "kN*m", "n*cm": "N*cm", "mn*m": "mN*m",
    "hz": "Hz", "khz": "kHz",
}

#: a record's command: a coil current [A] or a command voltage [V]
COMMAND_UNITS = ("A", "V")


def display_unit(unit: str) -> str:
    """A normalised unit as people write it (``ma`` -> ``mA``, ``n*m`` -> ``N*m``)."""
    return _DISPLAY.get(unit, unit)


def command_unit_of(unit: str | None) -> str:
    """``"V"`` for a voltage unit (``V``, ``mV``), ``"A"`` for a current unit or None."""
    if unit is None:
        return "A"
    return "V" if normalise_unit(unit) in UNITS["voltage"] else "A"


def command_name(command_unit: str) -> str:
    """``"current"`` for a coil current [A], ``"command"`` for a command voltage [V]."""
    return "command" if command_unit == "V" else "current"


def command_label(command_unit: str) -> str:
    """``"current [A]"`` or ``"command [V]"``: the axis and column label of a record's command."""
    return f"{command_name(command_unit)} [{command_unit}]"


def check_command_unit(unit: Any, where: str) -> str:
    """``unit`` when it is ``"A"`` or ``"V"``; a :class:`UnitError` naming ``where`` otherwise."""
    if unit not in COMMAND_UNITS:
        raise UnitError(f"{where}: command unit must be 'A' (coil current) or 'V' (command voltage), "
                        f"got {unit!r}")
    return str(unit)


_HEADER = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[\s*([^\[\]]*?)\s*\])?\s*$")


def normalise_unit(unit: str) -> str:
    """Lower-case a unit and write products as ``*`` (``N.m``, ``N m``, ``Nm`` -> ``n*m``)."""
    u = unit.strip().lower().replace("·", "*").replace(" ", "*").replace("⋅", "*")
    u = u.replace("µ", "u")
    u = re.sub(r"(?<=[a-z])\.(?=[a-z])", "*", u)
    aliases = {"nm": "n*m", "nmm": "n*mm", "knm": "kn*m", "degree": "deg", "degrees": "deg",
               "radian": "rad", "radians": "rad", "sec": "s", "amp": "a", "amps": "a",
               "volt": "v", "volts": "v",
               "n*m/rad": "n*m", "hertz": "hz"}
    return aliases.get(u, u)


def split_header(header: str) -> tuple[str, str | None]:
    """Split ``"name[unit]"`` into ``("name", "unit")``; the unit is None when absent."""
    m = _HEADER.match(str(header))
    if m is None:
        raise UnitError(f"column header {header!r}: cannot parse 'name[unit]'")
    name, unit = m.group(1).strip().lower(), m.group(2)
    return name, (unit if unit else None)


def dimension_of(unit: str) -> str:
    """The dimension (key of :data:`UNITS`) a unit string belongs to."""
    u = normalise_unit(unit)
    for dim, table in UNITS.items():
        if u in table:
            return dim
    raise UnitError(f"unknown unit {unit!r}")


def refuse_mega(unit: str) -> None:
    """Raise UnitError for a unit with a capital-M prefix (``MN``, ``MN*m``, ``Ms``).

    Units are read case-insensitively, so ``MN`` (mega) would silently become ``mN``
    (milli), 10^9 off; mrid reads no mega units.
    """
    u = normalise_unit(unit)
    if unit.strip().startswith("M") and u.startswith("m") and any(u in t and u[1:] in t for t in UNITS.values()):
        raise UnitError(f"unit {unit!r}: a capital M reads as mega, which mrid does not know; "
                        f"for milli write {'m' + unit.strip()[1:]!r}")


def to_si(unit: str, dimensions: tuple[str, ...] | str) -> float:
    """Factor converting a value in ``unit`` to SI.

    Parameters
    ----------
    unit : str
        Unit string as written by the user, e.g. ``"mm"``, ``"deg"``, ``"N*mm"``.
    dimensions : str or tuple of str
        Dimension(s) the quantity may have, e.g. ``("length", "angle")`` for a
        displacement.

    Returns
    -------
    float
        Multiply a value in ``unit`` by this to get SI.

    Raises
    ------
    UnitError
        If the unit is unknown or does not fit any of ``dimensions``, or has a capital
        M prefix (mega is not read; ``MN`` is not taken for ``mN``).
    """
    if isinstance(dimensions, str):
        dimensions = (dimensions,)
    refuse_mega(unit)
    u = normalise_unit(unit)
    for dim in dimensions:
        if u in UNITS[dim]:
            return UNITS[dim][u]
    allowed = sorted({display_unit(k) for d in dimensions for k in UNITS[d]})
    raise UnitError(f"unit {unit!r} does not fit a {'/'.join(dimensions)} (expected one of {', '.join(allowed)})")
