"""Metrics that say what happened: moves not reached, growing oscillations (checked on the arrays
and against the analytic linear oscillator)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mrid.models import BoucWen
from mrid.validation import run_scenarios, simulate, sweep

#: a gearbox that exerts no torque at all (alpha = c = 0): the arm is a pure PID loop
NO_GEARBOX = BoucWen(alpha=0.0, c=0.0, A=1.0, beta=1.0, gamma=1.0, n=2.0)
#: the linear PID loop of the seed's arm: no friction, no integral, no friction compensation
LINEAR = {"friction": 0.0, "ki": 0.0, "friction_comp_gain": 0.0}


def test_an_arm_that_stops_short_is_not_reached(table_text):
    # Table 1 in SI: the gearbox holds the arm short of the 10 deg step (stiction)
    r = simulate(table_text, "step", "PID")
    m = r.metrics
    target = math.radians(10.0)
    band = 0.01 * target
    assert r.position.max() < target - band  # from the arrays: never within the band
    assert not m.reached and not m.settled
    assert math.isnan(m.overshoot_deg) and math.isnan(m.overshoot[0])
    assert m.reach_fraction == pytest.approx(r.position.max() / target, rel=1e-12)
    assert m.shortfall_rad * 180 / math.pi == pytest.approx(np.degrees(target - r.position.max()), rel=1e-12)
    d = m.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["overshoot_deg"] is None and d["reached"] is False and d["settling_s"] is None
    assert d["events"][0]["overshoot_deg"] is None and d["events"][0]["reached"] is False
    assert 0.5 < d["reach_fraction"] < 0.99 and d["shortfall_deg"] > 0.1
    text = r.report()
    assert "overshoot not reached" in text and "not settled" in text
    assert f"{m.reach_fraction:.3f} of the move" in text and "overshoot 0" not in text


def test_an_overdamped_approach_is_reached_with_zero_overshoot():
    # strong viscous damping, no friction: the arm creeps into the band without crossing
    stiff = BoucWen(alpha=0.0, c=10.0, A=1.0, beta=1.0, gamma=1.0, n=2.0)
    r = simulate(stiff, "step", "PID", friction=0.0)
    target = math.radians(10.0)
    assert r.position.max() < target  # never crosses the target ...
    assert r.position.max() >= target * 0.99  # ... but enters the band
    assert r.metrics.reached and r.metrics.settled
    assert r.metrics.overshoot_deg == 0.0
    assert r.metrics.to_dict()["overshoot_deg"] == 0.0


def test_table2_and_claims_say_not_reached(table_text):
    res = run_scenarios(table_text, "step", preset="si")
    text = res.report()
    assert "not reached" in text.splitlines()[2]  # the overshoot row of the Table 2 layout
    assert "0.000" not in text.splitlines()[2]
    assert "Notes:" in text and "deg short of the target" in text
    rec = res.records()[0]
    assert rec["overshoot_deg"] is None and rec["overshoot_reduction"] is None


def half_cycle_ratio(kd: float, arm_inertia: float = 0.922, gear: float = 5.0, kp: float = 3.0) -> float:
    """Ratio of successive error peaks of J*phi'' = gear*(kp*e - kd*phi') per half period."""
    zeta = gear * kd / (2.0 * math.sqrt(gear * kp * arm_inertia))
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def peaks(r) -> np.ndarray:
    """|error| at the turning points of the arm, from the arrays."""
    s = np.sign(r.velocity)
    turn = np.flatnonzero((s[1:] != s[:-1]) & (s[1:] != 0) & (s[:-1] != 0)) + 1
    return np.abs(r.position[turn] - math.radians(10.0))


@pytest.mark.parametrize("kd, growing", [(-0.02, True), (-0.002, False), (1.0, False)])
def test_growing_oscillation_flag_on_the_linear_loop(kd, growing):
    r = simulate(NO_GEARBOX, "step", "PID", kd=kd, **LINEAR)
    p = peaks(r)
    ratio = half_cycle_ratio(kd)
    if kd < 0:  # the peaks grow at the analytic rate (negative damping)
        assert len(p) >= 5
        assert p[1:] / p[:-1] == pytest.approx(np.full(len(p) - 1, ratio), rel=2e-3)
        assert np.max(np.abs(r.motor_torque)) < 1.91  # linear: the motor never saturates
    assert r.metrics.growing_oscillation is growing
    assert r.metrics.to_dict()["growing_oscillation"] is growing
    assert r.metrics.to_dict()["events"][0]["growing_oscillation"] is growing
    if growing:
        assert ratio > 1.01 and r.metrics.growing_peaks[0] == len(p) - 1
        assert r.metrics.last_peak[0] == pytest.approx(p[-1], rel=1e-12)
        assert "growing oscillation after the move at 0 s" in r.report()
    elif kd < 0:  # grows, but by less than 1 % per half period: below the flag's threshold
        assert 1.0 < ratio < 1.01
    else:
        assert r.metrics.settled and r.metrics.reached


def test_sweep_flags_the_same_cases():
    df = sweep(NO_GEARBOX, "step", "PID", grid={"kd": [-0.02, -0.002, 1.0]}, **LINEAR)
    assert df["growing_oscillation"].tolist() == [True, False, False]
    assert df["reached"].tolist() == [True, True, True]
    single = simulate(NO_GEARBOX, "step", "PID", kd=-0.02, **LINEAR).metrics.scalars()
    row = df.iloc[0]
    for key, value in single.items():
        assert row[key] == value or (math.isnan(row[key]) and math.isnan(value)), key


def test_seed_scenarios_are_reached_and_not_growing():
    res = run_scenarios(None, "all")
    assert res.preset == "seed"
    for (scen, mode), r in res.responses.items():
        assert r.metrics.reached, (scen, mode)
        assert not r.metrics.growing_oscillation, (scen, mode)
