"""Energy: shoelace, EDC, C_eq (seed Eq. 1), damping table. Analytic truths."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrid.energy import (
    damping_table,
    energy_dissipated_per_cycle,
    equivalent_damping,
    record_damping,
    shoelace_area,
)
from mrid.loops import LoopRecord, RecordSet, segment_cycles


def test_shoelace_polygons():
    assert shoelace_area([0, 1, 1, 0], [0, 0, 1, 1]) == 1.0
    assert shoelace_area([0, 1, 1, 0], [0, 0, 1, 1], signed=True) == 1.0
    assert shoelace_area([0, 0, 1, 1], [0, 1, 1, 0], signed=True) == -1.0
    assert shoelace_area([0, 4, 0], [0, 0, 3]) == 6.0
    assert shoelace_area([1e9, 1e9 + 2, 1e9 + 2, 1e9], [5, 5, 8, 8]) == 6.0
    # L-shaped hexagon
    assert shoelace_area([0, 2, 2, 1, 1, 0], [0, 0, 1, 1, 2, 2]) == 3.0
    assert shoelace_area([0, 1], [0, 1]) == 0.0


@pytest.mark.parametrize("n", [7, 100, 4096])
def test_shoelace_sampled_ellipse(n):
    a, b = 3.0, 0.5
    th = 2 * np.pi * np.arange(n) / n
    area = shoelace_area(a * np.cos(th), b * np.sin(th))
    # the inscribed n-gon exactly, and pi*a*b in the limit
    assert area == pytest.approx(0.5 * n * a * b * math.sin(2 * math.pi / n), rel=1e-13)
    assert area == pytest.approx(math.pi * a * b, rel=(2 * math.pi / n) ** 2 / 6 * 1.01)


def _sine(f=1.37, fs=1000.3, amp=0.2, duration=6.3, phase=0.7, t0=0.0, load=None, kind="rotary"):
    t = t0 + np.arange(0.0, duration, 1.0 / fs)
    w = 2 * np.pi * f
    x = amp * np.sin(w * (t - t0) + phase)
    v = amp * w * np.cos(w * (t - t0) + phase)
    y = load(x, v) if load is not None else v
    return LoopRecord(time=t, displacement=x, load=y, velocity=v, current=0.0, kind=kind)


@pytest.mark.parametrize("fs", [1000.3, 20011.0])
def test_viscous_loop_gives_c(fs):
    c = 2.5
    row = record_damping(_sine(fs=fs, load=lambda x, v: c * v))
    # exact up to the polygon's O((2 pi / N)^2 / 6) discretisation, N samples per cycle
    n = fs / 1.37
    assert row.ceq == pytest.approx(c, rel=2 * (2 * np.pi / n) ** 2 / 6 + 1e-9)
    assert row.edc == pytest.approx(np.pi * c * 2 * np.pi * 1.37 * 0.2 ** 2, rel=1e-4)


def test_viscous_loop_linear_units():
    row = record_damping(_sine(load=lambda x, v: 1500.0 * v, kind="linear", amp=0.02))
    assert row.ceq == pytest.approx(1500.0, rel=3e-5)


def test_coulomb_loop_gives_4FA():
    f0, amp = 3.0, 0.2
    rec = _sine(amp=amp, fs=5000.7, load=lambda x, v: f0 * np.sign(v))
    edc = energy_dissipated_per_cycle(rec)
    np.testing.assert_allclose(edc, 4 * f0 * amp, rtol=2e-4)


def test_deg_and_rad_give_same_ceq(tmp_path):
    rec = _sine(load=lambda x, v: 0.4 * v + 1.5 * np.tanh(v / 0.05))
    df = pd.DataFrame({"time": rec.time, "current": 0.0, "displacement": rec.displacement,
                       "torque": rec.load})
    rad, deg = tmp_path / "rad.csv", tmp_path / "deg.csv"
    df.to_csv(rad, index=False)
    df.assign(displacement=np.degrees(rec.displacement)).rename(
        columns={"displacement": "angle[deg]"}).to_csv(deg, index=False)
    from mrid.loops import read_loops

    a = damping_table(read_loops(rad)).rows[0]
    b = damping_table(read_loops(deg)).rows[0]
    assert a.ceq == pytest.approx(b.ceq, rel=1e-12)
    assert a.amplitude == pytest.approx(b.amplitude, rel=1e-12)


def test_equivalent_damping_formula():
    assert equivalent_damping(2 * math.pi ** 2, 1.0, 1.0) == 1.0
    np.testing.assert_allclose(equivalent_damping([1.0, 4.0], 0.5, [1.0, 2.0]),
                               [1 / math.pi ** 2] * 2)


def _hysteretic(x, v):
    return 0.3 * v + 1.2 * np.tanh(v / 0.2) + 0.5 * x


@settings(max_examples=20, deadline=None)
@given(shift=st.floats(-1e4, 1e4, allow_nan=False))
def test_invariant_to_time_shift(shift):
    a = record_damping(_sine(load=_hysteretic))
    b = record_damping(_sine(load=_hysteretic, t0=shift))
    assert b.ceq == pytest.approx(a.ceq, rel=1e-9)
    assert b.edc == pytest.approx(a.edc, rel=1e-9)


@settings(max_examples=20, deadline=None)
@given(phase=st.floats(0.0, 2 * np.pi, allow_nan=False))
def test_invariant_to_starting_phase(phase):
    ref = record_damping(_sine(load=_hysteretic, phase=0.0))
    row = record_damping(_sine(load=_hysteretic, phase=phase))
    assert row.ceq == pytest.approx(ref.ceq, rel=1e-4)
    assert 6 <= row.cycles_used <= 7


def test_damping_table_outputs(tmp_path):
    recs = RecordSet([
        _sine(load=lambda x, v, c=c: c * v).with_(current=cur, test=f"t{cur}")
        for cur, c in [(1.0, 3.0), (0.0, 1.0)]])
    tab = damping_table(recs)
    assert [r.current for r in tab.rows] == [0.0, 1.0]  # sorted by current
    np.testing.assert_allclose(tab.column("ceq"), [1.0, 3.0], rtol=1e-4)
    text = tab.report()
    assert "C_eq[N*m*s/rad]" in text.splitlines()[0] and len(text.splitlines()) == 3
    recs_json = json.loads(json.dumps(tab.to_records()))
    assert {"current", "frequency", "amplitude", "edc", "ceq"} <= set(recs_json[0])
    df = tab.to_pandas()
    assert df.attrs["units"]["ceq"] == "N*m*s/rad" and len(df) == 2
    tab.write(tmp_path / "t.csv")
    head = (tmp_path / "t.csv").read_text().splitlines()[0]
    assert "ceq[N*m*s/rad]" in head and "edc[J]" in head
    tab.write(tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["units"]["ceq"] == "N*m*s/rad" and len(data["records"]) == 2
    tab.write(tmp_path / "t.h5")
    with h5py.File(tmp_path / "t.h5") as fh:
        assert fh["damping/ceq"].attrs["units"] == "N*m*s/rad"
        np.testing.assert_allclose(fh["damping/ceq"][()], tab.column("ceq"))


def test_seed_gearbox_table():
    from mrid.datasets import load_seed_gearbox

    tab = damping_table(load_seed_gearbox())
    assert len(tab) == 7 and all(r.cycles_used == 4 for r in tab.rows)
    ceq = tab.column("ceq")
    assert np.all(np.diff(ceq) > 0)  # C_eq grows with current
    assert tab.rows[0].amplitude == pytest.approx(math.radians(10), rel=1e-6)


def test_segmentation_reused():
    rec = _sine()
    seg = segment_cycles(rec)
    assert record_damping(seg) == record_damping(rec)


def test_frequency_from_cycles(caplog):
    # the record claims 1.4 Hz, the cycles say 1.37 Hz
    rec = _sine(load=lambda x, v: 2.0 * v).with_(frequency=1.4)
    given_row = record_damping(rec)
    assert given_row.frequency == 1.4 and "given frequency 1.4 Hz" in caplog.text
    cyc = record_damping(rec, frequency_from="cycles")
    assert cyc.frequency == pytest.approx(1.37, rel=1e-6) == cyc.measured_frequency
    assert cyc.ceq == pytest.approx(2.0, rel=1e-4)
    with pytest.raises(ValueError, match="frequency_from"):
        record_damping(rec, frequency_from="nominal")
