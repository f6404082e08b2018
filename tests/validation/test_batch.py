"""The batch API agrees with single simulations and sweeps gains, currents and loads."""

from __future__ import annotations

import numpy as np
import pytest

from mrid.validation import simulate, sweep

SEED = {"pid_units": "deg", "fc_units": "deg", "gearbox_units": "deg"}


def test_sweep_matches_simulate(table_swapped):
    grid = {"kp": [2.0, 3.0], "current_large": [0.5, 1.0], "inertia": [0.922, 1.5],
            "mode": ["PID+VD", "PID+IVD"]}
    df = sweep(table_swapped, "pick-and-place", grid=grid, **SEED)
    assert len(df) == 16
    assert sorted(zip(df["kp"], df["current_large"], df["inertia"], df["mode"], strict=True)) == sorted(
        (kp, i, j, m) for kp in grid["kp"] for i in grid["current_large"] for j in grid["inertia"]
        for m in grid["mode"])
    for _, row in df.iterrows():
        r = simulate(table_swapped, "pick-and-place", row["mode"], kp=row["kp"],
                     current_large=row["current_large"], inertia=row["inertia"], **SEED)
        assert row["overshoot_deg"] == pytest.approx(r.metrics.overshoot_deg, rel=1e-12)
        assert row["energy_j"] == pytest.approx(r.metrics.motor_energy, rel=1e-12)
        s = r.metrics.settling_s
        assert np.isnan(s) == np.isnan(row["settling_s"])
        assert np.isnan(s) or row["settling_s"] == pytest.approx(s, rel=1e-12)


def test_sweep_over_tables(table_text, table_swapped):
    df = sweep(None, "step", "PID", cases=[{"table": table_text}, {"table": table_swapped}], **SEED)
    assert len(df) == 2
    for k, table in enumerate((table_text, table_swapped)):
        r = simulate(table, "step", "PID", **SEED)
        assert df["overshoot_deg"].iloc[k] == pytest.approx(r.metrics.overshoot_deg, rel=1e-12)
        assert df["energy_j"].iloc[k] == pytest.approx(r.metrics.motor_energy, rel=1e-12)
    assert df["overshoot_deg"].iloc[0] != pytest.approx(df["overshoot_deg"].iloc[1], rel=1e-3)
