"""CSV loop files: aliases, units, grouping, exact round trip, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrid.exceptions import LoopFormatError
from mrid.loops import LoopRecord, RecordSet, read_csv, read_loops, write_csv

pytestmark = pytest.mark.usefixtures("text_parser")  # numpy and pandas parsers (conftest)


def _records(kind="rotary", n=200, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i, cur in enumerate([0.0, 0.5, 0.5]):
        out.append(LoopRecord(
            time=np.cumsum(rng.uniform(1e-4, 1e-3, n)), displacement=rng.normal(size=n),
            load=rng.normal(size=n) * 1e3, current=cur, kind=kind, test=f"0{i}",
            velocity=rng.normal(size=n), frequency=1.25, amplitude=0.1 + i))
    return RecordSet(out)


@pytest.mark.parametrize("kind", ["rotary", "linear"])
def test_round_trip_is_exact(tmp_path, kind):
    recs = _records(kind)
    path = tmp_path / "loops.csv"
    write_csv(recs, path)
    back = read_loops(path)
    assert back.kind == kind and len(back) == len(recs)
    for a, b in zip(recs, back, strict=True):
        assert (a.test, a.current, a.frequency, a.amplitude) == \
            (b.test, b.current, b.frequency, b.amplitude)
        for f in ("time", "displacement", "load", "velocity"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_aliases_units_and_split_by_current(tmp_path):
    p = tmp_path / "a.csv"
    rows = ["t[ms],I[mA],angle[deg],Torque[N*mm],Velocity[deg/s]"]
    for k in range(6):
        cur = 0 if k < 3 else 500
        rows.append(f"{(k % 3) * 10},{cur},{k * 1.0},{k * 1000.0},{k * 2.0}")
    p.write_text("\n".join(rows) + "\n")
    rs = read_csv(p)
    assert len(rs) == 2 and rs.kind == "rotary"
    r = rs[1]
    assert r.current == pytest.approx(0.5) and r.test == "0.5A"
    np.testing.assert_allclose(r.time, [0, 0.01, 0.02])
    np.testing.assert_allclose(r.displacement, np.radians([3, 4, 5]))
    np.testing.assert_allclose(r.load, [3, 4, 5])
    np.testing.assert_allclose(r.velocity, np.radians([6, 8, 10]))


def test_linear_units_and_units_option(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("time,current,position,force[kN],test\n0,1,1,1,a\n1,1,2,2,a\n")
    r = read_csv(p, units="displacement=mm")[0]
    np.testing.assert_allclose(r.displacement, [1e-3, 2e-3])
    np.testing.assert_allclose(r.load, [1e3, 2e3])
    assert r.kind == "linear" and r.test == "a"


def test_non_contiguous_groups(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("time,current,displacement,torque,test\n"
                 "0,0,1,1,a\n0,1,1,1,b\n1,0,2,2,a\n1,1,3,3,b\n")
    rs = read_csv(p)
    assert [r.test for r in rs] == ["a", "b"]
    np.testing.assert_allclose(rs.by_test("b").displacement, [1, 3])


BAD = [
    ("", "empty file"),
    ("time,current,displacement,torque\n", "no data rows"),
    ("Zeit,Strom,Winkel,Moment\n0,0,0,1\n", "cannot map the header .* missing column time, "
     "current, displacement; found 'Zeit' -> ignored, .*'Moment' -> torque.*name\\[unit\\]"),
    ("time,current,displacement\n0,0,0\n", "missing column torque or force"),
    ("time,displacement,torque\n0,0,0\n", "missing column current"),
    ("time,current,displacement,torque\n0,0,0,0\n1,0,abc,0\n",
     "column 'displacement', line 3: not a number"),
    ("time,current,displacement,torque\n0,0,0,0\n1,0,nan,0\n",
     "column 'displacement', line 3: missing or NaN"),
    ("time,current,displacement,torque\n0,0,0,0\n1,0,0,inf\n", "column 'torque', line 3: infinite"),
    ("time,current,displacement,torque\n0,0,0,0\n1,0,1,1\n0.5,0,2,2\n",
     "line 4: time is decreasing"),
    ("time,current,displacement,torque\n0,0,0,0\n0,0,1,1\n", "line 3: time is duplicated"),
    ("time,current,displacement[mm],torque\n0,0,0,0\n", "mixed units"),
    ("time,current,displacement,torque,force\n0,0,0,0,0\n", "both a torque and a force"),
    ("time,current,angle,displacement,torque\n0,0,0,0,0\n",
     "ambiguous header: 'angle' \\(column 3\\) and 'displacement' \\(column 4\\) both map to displacement"),
    ("time,current,displacement[furlong],torque\n0,0,0,0\n", "unit 'furlong'"),
]


@pytest.mark.parametrize(("text", "match"), BAD)
def test_bad_csv(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(LoopFormatError, match=match) as info:
        read_loops(p)
    assert str(p) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(LoopFormatError, match="no such file"):
        read_loops(tmp_path / "nope.csv")


def test_wrong_option_for_format(tmp_path):
    p = tmp_path / "a.csv"
    write_csv(_records(), p)
    with pytest.raises(LoopFormatError, match="pattern"):
        read_loops(p, pattern="x")
    with pytest.raises(TypeError):
        read_loops(p, colour="red")


def test_deg_header_matches_rad(tmp_path):
    t = np.arange(50) / 50
    p1, p2 = tmp_path / "r.csv", tmp_path / "d.csv"
    p1.write_text("time,current,displacement,torque\n" + "\n".join(
        f"{float(a)!r},0,{float(b)!r},1" for a, b in zip(t, np.radians(t * 10), strict=True)))
    p2.write_text("time,current,displacement[deg],torque\n" + "\n".join(
        f"{float(a)!r},0,{float(b)!r},1" for a, b in zip(t, t * 10, strict=True)))
    np.testing.assert_allclose(read_csv(p1)[0].displacement, read_csv(p2)[0].displacement,
                               rtol=1e-15, atol=0)
    assert math.isclose(read_csv(p2)[0].displacement[-1], math.radians(9.8))
