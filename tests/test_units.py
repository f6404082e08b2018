import math

import pytest

from mrid.exceptions import UnitError
from mrid.units import dimension_of, split_header, to_si


@pytest.mark.parametrize(
    ("header", "name", "unit"),
    [("displacement[deg]", "displacement", "deg"), ("Force [kN]", "force", "kN"),
     ("torque[N*mm]", "torque", "N*mm"), ("time", "time", None), (" velocity [mm/s] ", "velocity", "mm/s")],
)
def test_split_header(header, name, unit):
    assert split_header(header) == (name, unit)


@pytest.mark.parametrize(
    ("unit", "dims", "factor"),
    [("deg", ("length", "angle"), math.pi / 180), ("mm", ("length", "angle"), 1e-3),
     ("N*mm", "torque", 1e-3), ("N.m", "torque", 1.0), ("Nm", "torque", 1.0), ("kN", "force", 1e3),
     ("mm/s", ("linear_velocity", "angular_velocity"), 1e-3), ("rpm", "angular_velocity", math.pi / 30),
     ("ms", "time", 1e-3), ("mA", "current", 1e-3)],
)
def test_to_si(unit, dims, factor):
    assert to_si(unit, dims) == pytest.approx(factor, rel=1e-15)


def test_unit_of_wrong_dimension_is_rejected():
    with pytest.raises(UnitError, match="'deg' does not fit a force"):
        to_si("deg", "force")


def test_unknown_unit():
    with pytest.raises(UnitError, match="unknown unit 'furlong'"):
        dimension_of("furlong")


@pytest.mark.parametrize("unit", ["MN", "MN*m", "MA", "Ms", "Mrad"])
def test_capital_m_is_not_read_as_milli(unit):
    with pytest.raises(UnitError, match="a capital M reads as mega"):
        to_si(unit, ("force", "torque", "current", "time", "angle"))


def test_milli_and_metre_still_read():
    assert to_si("mN", "force") == 1e-3 and to_si("M", "length") == 1.0 and to_si("mm", "length") == 1e-3
