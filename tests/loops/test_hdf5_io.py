"""HDF5 loop files: exact round trip, layout, bad input."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mrid.exceptions import LoopFormatError
from mrid.loops import LoopRecord, RecordSet, read_hdf5, read_loops, write_hdf5


def _records(kind="rotary"):
    rng = np.random.default_rng(3)
    return RecordSet([
        LoopRecord(time=np.cumsum(rng.uniform(1e-4, 1e-3, 300)),
                   displacement=rng.normal(size=300), load=rng.normal(size=300),
                   current=c, kind=kind, test=name,
                   velocity=rng.normal(size=300) if i else None,
                   frequency=2.0 if i else None, amplitude=0.3 if i else None,
                   metadata={"note": "x"})
        for i, (c, name) in enumerate([(1.0, "z/last"), (0.0, "a first"), (0.5, "m")])])


@pytest.mark.parametrize("compression", [None, "gzip"])
@pytest.mark.parametrize("kind", ["rotary", "linear"])
def test_round_trip_is_exact(tmp_path, kind, compression):
    recs = _records(kind)
    p = tmp_path / "loops.h5"
    write_hdf5(recs, p, compression=compression)
    back = read_loops(p)
    assert [r.test for r in back] == [r.test for r in recs]  # written order kept
    for a, b in zip(recs, back, strict=True):
        assert (a.current, a.kind, a.frequency, a.amplitude) == \
            (b.current, b.kind, b.frequency, b.amplitude)
        assert b.metadata["note"] == "x"
        for f in ("time", "displacement", "load", "velocity"):
            x, y = getattr(a, f), getattr(b, f)
            assert (x is None and y is None) or np.array_equal(x, y), f


def test_layout_and_stamp(tmp_path):
    p = tmp_path / "loops.h5"
    write_hdf5(_records(), p)
    with h5py.File(p) as fh:
        assert fh.attrs["format"] == "mrid-loops" and fh.attrs["format_version"] == 1
        assert "mrid_version" in fh.attrs
        g = fh["m"]
        assert g.attrs["current"] == 0.5 and g["load"].attrs["units"] == "N*m"
        assert g["displacement"].attrs["units"] == "rad"


def test_foreign_units_and_torque_name(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as fh:
        g = fh.create_group("run1")
        g.attrs["current"] = 0.2
        g.create_dataset("time", data=[0.0, 1.0, 2.0])
        d = g.create_dataset("displacement", data=[0.0, 90.0, 180.0])
        d.attrs["units"] = "deg"
        t = g.create_dataset("torque", data=[1.0, 2.0, 3.0])
        t.attrs["units"] = "N*mm"
    r = read_hdf5(p)[0]
    np.testing.assert_allclose(r.displacement, [0, np.pi / 2, np.pi])
    np.testing.assert_allclose(r.load, [1e-3, 2e-3, 3e-3])
    assert r.kind == "rotary" and r.test == "run1"


def test_unreadable_and_bad_groups(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_bytes(b"not an hdf5 file at all")
    with pytest.raises(LoopFormatError, match="not a readable HDF5"):
        read_loops(p)
    q = tmp_path / "nogroups.h5"
    with h5py.File(q, "w"):
        pass
    with pytest.raises(LoopFormatError, match="no record groups"):
        read_loops(q)
    r = tmp_path / "noload.h5"
    with h5py.File(r, "w") as fh:
        g = fh.create_group("a")
        g.attrs.update(current=0.0, kind="rotary")
        g.create_dataset("time", data=[0.0, 1.0])
        g.create_dataset("displacement", data=[0.0, 1.0])
    with pytest.raises(LoopFormatError, match="a: missing dataset load"):
        read_loops(r)
    s = tmp_path / "nan.h5"
    with h5py.File(s, "w") as fh:
        g = fh.create_group("a")
        g.attrs.update(current=0.0, kind="rotary")
        g.create_dataset("time", data=[0.0, 1.0])
        g.create_dataset("displacement", data=[0.0, np.nan])
        g.create_dataset("load", data=[0.0, 1.0])
    with pytest.raises(LoopFormatError, match="displacement is not finite"):
        read_loops(s)


@pytest.mark.parametrize("attr", ["current", "frequency", "order"])
def test_non_numeric_attribute_names_group_and_attribute(tmp_path, attr):
    p = tmp_path / "attr.h5"
    with h5py.File(p, "w") as fh:
        g = fh.create_group("a")
        g.attrs.update(current=0.0, kind="rotary")
        g.attrs[attr] = "abc"
        for name in ("time", "displacement", "load"):
            g.create_dataset(name, data=[0.0, 1.0])
    with pytest.raises(LoopFormatError, match=rf"attr.h5:/a: attribute '{attr}' is not a number \('abc'\)"):
        read_loops(p)
