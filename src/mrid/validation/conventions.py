"""The conventions the seed leaves unstated, as explicit options, and the named presets.

The seed (Section 3, Eq. 4-8) does not say in which unit the PID error, the
friction-compensation velocity and the displacement driving the Bouc-Wen model are
taken, nor which of Table 1's unlabelled constants is A, beta or gamma, and Eq. 4 as
printed is anti-dissipative.  Each of these is one field of :class:`Conventions`
(or, for the Table 1 reading, a preset key) so that a result always says under
which reading it was obtained.  See ``docs/validation.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from ..exceptions import InputError
from ..units import DEG_PER_RAD

UNITS = ("rad", "deg")
EQ4_FORMS = ("dissipative", "literal")
BAND_REFERENCES = ("target", "move")


def unit_scale(unit: str) -> float:
    """Factor from rad (or rad/s) to ``unit`` ("rad" -> 1, "deg" -> 180/pi)."""
    return 1.0 if unit == "rad" else DEG_PER_RAD


@dataclass(frozen=True)
class Conventions:
    """Unstated conventions of the seed's arm simulation.

    Parameters
    ----------
    pid_units : {"rad", "deg"}
        Unit of the position error (and its integral and derivative) that the PID
        gains multiply (Eq. 6).  kp = 3 per deg saturates the motor above 0.64 deg of
        error; kp = 3 per rad gives 0.52 N*m for the 10 deg step.
    fc_units : {"rad", "deg"} or None
        Unit of the arm velocity that k_f multiplies in the friction compensation
        (Eq. 7) [rad/s or deg/s]; ``None`` follows ``pid_units``.
    gearbox_units : {"rad", "deg"}
        Unit of the output-shaft displacement and velocity fed to the Bouc-Wen model
        (Eq. 2-3), i.e. the unit in which Table 1 was identified.  With "deg", z is
        stepped over the displacement in deg and c multiplies the velocity in deg/s.
    eq4 : {"dissipative", "literal"}
        "dissipative" (default): ``J*phi'' = 5*T_m - T_VD - T_f*sign(phi')``, the
        intent stated in the seed (the torques always oppose the motion).  "literal":
        Eq. 4 as printed, ``- T_VD*sign(phi')``, which pushes the arm along its motion
        whenever ``T_VD`` and ``phi'`` are both negative.
    settle_band : float
        Half-width of the settling band as a fraction (0.01: +/-1 %, NOTES point 6) [1].
    settle_reference : {"target", "move"}
        The band is a fraction of ``|target|`` (the seed's wording; the move size is used
        for a target of 0) or of the move size ``|target - start|``.
    """

    pid_units: str = "rad"
    fc_units: str | None = None
    gearbox_units: str = "rad"
    eq4: str = "dissipative"
    settle_band: float = 0.01
    settle_reference: str = "target"

    def __post_init__(self) -> None:
        for name in ("pid_units", "gearbox_units"):
            if getattr(self, name) not in UNITS:
                raise InputError(f"{name} must be 'rad' or 'deg', got {getattr(self, name)!r}")
        if self.fc_units is not None and self.fc_units not in UNITS:
            raise InputError(f"fc_units must be 'rad', 'deg' or None, got {self.fc_units!r}")
        if self.eq4 not in EQ4_FORMS:
            raise InputError(f"eq4 must be 'dissipative' or 'literal', got {self.eq4!r}")
        if self.settle_reference not in BAND_REFERENCES:
            raise InputError(
                f"settle_reference must be 'target' or 'move', got {self.settle_reference!r}"
            )
        if not (0.0 < self.settle_band < 1.0):
            raise InputError(f"settle_band must be in (0, 1), got {self.settle_band!r}")

    @property
    def fc_units_resolved(self) -> str:
        """The friction-compensation velocity unit after following ``pid_units``."""
        return self.pid_units if self.fc_units is None else self.fc_units

    def label(self) -> str:
        """Short text such as ``pid=deg fc=deg gearbox=rad eq4=dissipative``."""
        return (
            f"pid={self.pid_units} fc={self.fc_units_resolved} gearbox={self.gearbox_units} "
            f"eq4={self.eq4}"
        )


CONVENTION_FIELDS = tuple(f.name for f in fields(Conventions))

#: Named presets: option name -> value, applied before the caller's options.
#: ``reading`` selects the Table 1 reading of the seed table (when no table is given).
#: The ``seed`` preset is the combination closest to the seed's Table 2 found by
#: ``docs/make_reproduction_report.py`` (see ``docs/reproduction.md``).
PRESETS: dict[str, dict[str, Any]] = {
    "si": {
        "reading": "text-order",
        "pid_units": "rad",
        "fc_units": None,
        "gearbox_units": "rad",
        "eq4": "dissipative",
    },
    "seed": {
        "reading": "swapped",
        "pid_units": "deg",
        "fc_units": "deg",
        "gearbox_units": "deg",
        "eq4": "dissipative",
        "settle_reference": "target",
    },
}


#: ``preset="auto"``: the seed preset for the seed's own Table 1 (no table given), si otherwise
AUTO = "auto"

_DEFAULT_REASON = {
    "seed": "the default without a table, for the seed's own Table 1: the reading closest to the "
            "seed's Table 2",
    "si": "the default for a given table or model: a parameter table is SI, displacement in rad, "
          "so its closed loop is run in SI",
}


def choose_preset(table_or_model: Any, preset: str | None = AUTO) -> tuple[str | None, str]:
    """The preset a closed-loop run uses, and why.

    Parameters
    ----------
    table_or_model : ParameterTable, BoucWen or None
        The gearbox; ``None`` is the seed's own Table 1.
    preset : str or None
        ``"auto"``: ``"seed"`` without a table, ``"si"`` with one (a fitted table is
        SI, and the seed preset's degree conventions were chosen to match the seed's
        Table 2 with Table 1, not to validate other devices); a name is used as given;
        ``None``: no preset (the defaults of :func:`~mrid.validation.simulate`).

    Returns
    -------
    (str or None, str)
        The preset's name and a sentence saying why it is in force.  A preset given
        explicitly that equals the default gets the default's sentence, so results
        do not depend on whether the default was spelled out.
    """
    default = "seed" if table_or_model is None else "si"
    if preset == AUTO:
        preset = default
    if preset is None:
        return None, "no preset: the defaults of simulate() (every unit in rad)"
    preset_options(preset)  # InputError for an unknown name
    if preset == default:
        return preset, _DEFAULT_REASON[default]
    what = "the seed's own Table 1" if table_or_model is None else "a given table"
    return preset, f"given explicitly; the default for {what} is {default}"


def preset_options(preset: str | None) -> dict[str, Any]:
    """The options of a named preset (``None`` -> no options); InputError if unknown."""
    if preset is None:
        return {}
    try:
        return dict(PRESETS[preset])
    except KeyError:
        raise InputError(
            f"unknown preset {preset!r} (expected one of {', '.join(PRESETS)})"
        ) from None


def with_options(conv: Conventions, **options: Any) -> Conventions:
    """A copy of ``conv`` with some fields replaced."""
    return replace(conv, **options)
