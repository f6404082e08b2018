"""Bundled datasets: present as package data, regenerated bit for bit, licence beside the data."""

from __future__ import annotations

import hashlib
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from mrid import datasets

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "datasets" / "seed_gearbox" / "make_seed_gearbox.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("make_seed_gearbox", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_seed_gearbox_conditions():
    rs = datasets.load_seed_gearbox()
    assert len(rs) == 7 and rs.kind == "rotary"
    np.testing.assert_allclose(rs.currents, [0, 0.2, 0.4, 0.5, 0.7, 0.9, 1.0])
    r = rs[0]
    assert r.n_samples == 5000 and r.time[1] - r.time[0] == pytest.approx(1e-3)
    assert np.max(np.abs(r.displacement)) == pytest.approx(math.radians(10), rel=1e-6)


@pytest.mark.skipif(not SCRIPT.is_file(), reason="datasets/ not present (installed package)")
def test_seed_gearbox_regenerates_bit_for_bit(tmp_path):
    mod = _load_script()
    fresh = mod.synthesise()
    for a, b in zip(fresh, datasets.load_seed_gearbox(), strict=True):
        assert a.test == b.test and a.current == b.current
        for f in ("time", "displacement", "load", "velocity"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
    from mrid.loops import write_csv

    write_csv(fresh, tmp_path / "seed_gearbox.csv")
    digest = [hashlib.sha256(p.read_bytes()).hexdigest()
              for p in (tmp_path / "seed_gearbox.csv", datasets.seed_gearbox_path("csv"))]
    assert digest[0] == digest[1]


def test_utfsm_bundled_with_licence():
    assert "MIT License" in datasets.utfsm_license_path().read_text()
    rs = datasets.load_utfsm()
    assert len(rs) == 30 and rs.kind == "linear"
