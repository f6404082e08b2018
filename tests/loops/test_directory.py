"""The directory importer: options, the real UTFSM data, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mrid.exceptions import LoopFormatError
from mrid.loops import read_loops

UTFSM = Path(__file__).resolve().parents[3] / "shared" / "data" / "mr-damper-utfsm"
OPTIONS = {
    "pattern": r"(?P<amplitude>[0-9x]+)mm(?P<frequency>[0-9x]+)Hz(?P<current>[0-9x]+)A\.txt",
    "decimal_mark": "x",
    "columns": "time,displacement,velocity,force",
    "units": "displacement=mm,velocity=mm/s,force=N",
}


@pytest.mark.skipif(not UTFSM.is_dir(), reason="shared UTFSM data not present")
def test_utfsm_folder_loads_through_options():
    rs = read_loops(UTFSM, **OPTIONS)
    assert len(rs) == 30 and rs.kind == "linear"
    np.testing.assert_allclose(rs.currents, [0, 0.25, 0.5, 0.75, 1.0])
    r = rs.by_test("25mm0x25Hz0x75A")
    assert r.current == 0.75 and r.frequency == 0.25 and r.amplitude == pytest.approx(0.025)
    raw = np.loadtxt(UTFSM / "25mm0x25Hz0x75A.txt")
    np.testing.assert_allclose(r.displacement, raw[:, 1] * 1e-3, rtol=1e-15)
    np.testing.assert_allclose(r.velocity, raw[:, 2] * 1e-3, rtol=1e-15)
    np.testing.assert_array_equal(r.load, raw[:, 3])
    assert 0.0240 < np.ptp(r.displacement) / 2 < 0.0250


def test_bundled_utfsm_matches_folder():
    from mrid.datasets import load_utfsm

    rs = load_utfsm()
    assert len(rs) == 30
    if UTFSM.is_dir():
        src = read_loops(UTFSM, **OPTIONS)
        for a in src:
            b = rs.by_test(a.test)
            assert np.array_equal(a.load, b.load) and np.array_equal(a.time, b.time)


def test_utfsm_style_folder_from_the_bundled_copy(tmp_path):
    """Without the shared original: write bundled records back as the rig's text files
    (mm, mm/s, N, names with 'x' for the decimal point) and read them with the options."""
    from mrid.datasets import load_utfsm

    rs = load_utfsm()
    folder = tmp_path / "utfsm"
    folder.mkdir()
    picked = [rs.by_test(t) for t in ("25mm0x25Hz0x75A", "2mm5Hz1A", "10mm1Hz0A")]
    for r in picked:
        cols = np.column_stack([r.time, r.displacement * 1e3, r.velocity * 1e3, r.load])
        np.savetxt(folder / f"{r.test}.txt", cols, fmt="%.17g")
    back = read_loops(folder, **OPTIONS)
    assert len(back) == 3 and back.kind == "linear"
    for r in picked:
        b = back.by_test(r.test)
        assert b.current == r.current and b.frequency == r.frequency and b.amplitude == r.amplitude
        np.testing.assert_allclose(b.displacement, r.displacement, rtol=1e-14, atol=1e-18)
        np.testing.assert_array_equal(b.load, r.load)


def _folder(tmp_path, files):
    d = tmp_path / "rig"
    d.mkdir()
    for name, text in files.items():
        (d / name).write_text(text)
    return d


def test_generic_folder_with_test_group_and_skip(tmp_path):
    d = _folder(tmp_path, {"run-a_I0p5.dat": "0 1 9 2\n0.1 2 9 3\n", "notes.txt": "hello",
                           "run-b_I1p0.dat": "0 1 9 2\n0.1 2 9 3\n"})
    rs = read_loops(d, pattern=r"run-(?P<test>\w)_I(?P<current>[0-9p]+)\.dat",
                    decimal_mark="p", columns="t,angle,skip,torque", units="angle=deg")
    assert [r.test for r in rs] == ["a", "b"] and rs.kind == "rotary"
    assert rs[0].current == 0.5
    np.testing.assert_allclose(rs[0].displacement, np.radians([1, 2]))


@pytest.mark.parametrize(("files", "options", "match"), [
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,force,velocity",
                            "pattern": r"(?P<current>\d)A\.txt"}, "has 3 columns"),
    ({"1A.txt": "0 1 2\n1 x 3\n"}, {"columns": "time,displacement,force",
                                   "pattern": r"(?P<current>\d)A\.txt"},
     "1A.txt: column 'displacement', line 2: not a number"),
    ({"1A.txt": "0 1 2\n0 2 3\n"}, {"columns": "time,displacement,force",
                                   "pattern": r"(?P<current>\d)A\.txt"}, "line 2: time is dup"),
    ({"1A.txt": ""}, {"columns": "time,displacement,force",
                      "pattern": r"(?P<current>\d)A\.txt"}, "empty file"),
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,force",
                            "pattern": r"(?P<amps>\d)A\.txt"}, "unknown group"),
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,force",
                            "pattern": r"(?P<current>\d)B\.txt"}, "no file matches"),
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,force"}, "current is unknown"),
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,colour",
                            "pattern": r"(?P<current>\d)A\.txt"}, "unknown column 'colour'"),
    ({"1A.txt": "0 1 2\n"}, {"pattern": r"(?P<current>\d)A\.txt"}, "needs the columns option"),
    ({"1A.txt": "0 1 2\n"}, {"columns": "time,displacement,force", "units": "displacement=deg",
                            "pattern": r"(?P<current>\d)A\.txt"}, "mixed units"),
])
def test_bad_folders(tmp_path, files, options, match):
    d = _folder(tmp_path, files)
    with pytest.raises(LoopFormatError, match=match):
        read_loops(d, **options)
