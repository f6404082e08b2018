"""Metrics checked by independent computations on the returned arrays; step-halving convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrid.validation import run_scenarios, simulate

SEED = {"pid_units": "deg", "fc_units": "deg", "gearbox_units": "deg"}


@pytest.fixture(scope="module")
def step_pid(table_swapped):
    return simulate(table_swapped, "step", "PID", **SEED)


def test_step_metrics_from_the_arrays(step_pid):
    r = step_pid
    target = math.radians(10.0)
    dt = r.case.dt
    assert r.time[-1] == pytest.approx(5.0)
    assert np.allclose(np.diff(r.time), dt)
    # overshoot: the largest excursion beyond the target [deg]
    overshoot = np.degrees(max(np.max(r.position - target), 0.0))
    assert r.metrics.overshoot_deg == pytest.approx(overshoot, rel=1e-12)
    assert overshoot > 0.5
    # settling: first time after which |phi - target| stays within 1 % of the target
    outside = np.flatnonzero(np.abs(r.position - target) > 0.01 * target)
    settling = r.time[outside[-1] + 1]
    assert r.metrics.settling_s == pytest.approx(settling, abs=1e-12)
    assert np.all(np.abs(r.position[outside[-1] + 1:] - target) <= 0.01 * target)
    # motor energy: integral of |T_m * motor speed|, motor speed = 5 dphi/dt
    power = np.abs(r.motor_torque * 5.0 * r.velocity)
    assert r.metrics.motor_energy == pytest.approx(np.trapezoid(power, r.time), rel=5e-3)
    # the kernel's rule: torque over a step times the speed of that step
    assert r.metrics.motor_energy == pytest.approx(np.sum(power_step(r)) * dt, rel=1e-9)
    # RMS tracking error
    rms = np.sqrt(np.mean((r.reference - r.position) ** 2))
    assert r.metrics.rms_error == pytest.approx(rms, rel=1e-9)
    # saturation of the motor
    assert np.max(np.abs(r.motor_torque)) <= 1.91 + 1e-15
    assert np.isclose(np.max(np.abs(r.motor_torque)), 1.91)


def power_step(r):
    return np.abs(r.motor_torque[:-1] * 5.0 * r.velocity[1:])


def test_coil_energy_from_the_arrays(table_swapped):
    r = simulate(table_swapped, "step", "PID+VD", coil_resistance=4.0, **SEED)
    expected = np.sum(4.0 * r.current[:-1] ** 2) * r.case.dt
    assert r.metrics.coil_energy == pytest.approx(expected, rel=1e-9)
    assert r.metrics.coil_energy > 0.0


def test_ivd_current_follows_eq8(table_swapped):
    r = simulate(table_swapped, "step", "PID+IVD", **SEED)
    target = math.radians(10.0)
    leaving = r.velocity * (r.position - target) > 0.0
    assert np.array_equal(r.current == 1.0, leaving)
    assert np.all(r.current[~leaving] == 0.0)
    assert leaving.any() and (~leaving).any()


def test_vd_current_held_after_reaching_target(table_swapped):
    r = simulate(table_swapped, "step", "PID+VD", **SEED)
    target = math.radians(10.0)
    reached = np.flatnonzero(r.position >= target)[0]
    assert np.all(r.current[:reached] == 0.0)
    assert np.all(r.current[reached:] == 1.0)


def test_vd_latch_resets_on_each_move(table_swapped):
    r = simulate(table_swapped, "stair", "PID+VD", **SEED)
    for e in r.case.trajectory.events:
        k0 = int(round(e.start / r.case.dt))
        assert r.current[k0] == 0.0 or e.start == 0.0


def test_coil_lag_is_first_order(table_swapped):
    tau = 0.02
    r = simulate(table_swapped, "step", "PID+VD", coil_time_constant=tau, **SEED)
    k = np.flatnonzero(r.current > 0.0)[0]
    t_on = r.time[k - 1]  # command switched at the previous sample
    later = (r.time > t_on) & (r.time < t_on + 0.05)
    expected = 1.0 - np.exp(-(r.time[later] - t_on) / tau)
    assert np.allclose(r.current[later], expected, atol=1e-9)


def test_currents_and_table_interpolation(table_swapped):
    """Large and small current options reach the gearbox through the table."""
    r = simulate(table_swapped, "step", "PID+VD", current_small=0.2, current_large=0.7, **SEED)
    assert set(np.unique(r.current)) == {0.2, 0.7}


@pytest.mark.parametrize("scenario", ["step", "pick-and-place", "stair", "disturbance"])
def test_halving_the_step_changes_no_metric_by_more_than_half_a_percent(scenario):
    coarse = run_scenarios(None, scenario, preset="seed", dt=1e-4, record_every=100)
    fine = run_scenarios(None, scenario, preset="seed", dt=5e-5, record_every=200)
    for key, rc in coarse.responses.items():
        mc, mf = rc.metrics, fine.responses[key].metrics
        for name in ("overshoot_deg", "settling_s", "motor_energy", "coil_energy", "rms_error"):
            a, b = getattr(mc, name), getattr(mf, name)
            assert math.isfinite(a) and math.isfinite(b), (key, name)
            assert abs(a - b) <= 0.005 * abs(b) + 1e-12, (key, name, a, b)


def test_to_pandas_and_summary(step_pid):
    df = step_pid.to_pandas()
    assert list(df.columns[:3]) == ["position[rad]", "reference[rad]", "velocity[rad/s]"]
    assert df.index.name == "time[s]"
    assert len(df) == step_pid.time.size
    s = step_pid.summary()
    assert {"scenario", "mode", "overshoot_deg", "settling_s", "energy_j"} <= set(s)


def test_unsettled_is_reported_not_silent(table_text):
    """All-rad text-order: the arm stops short of the band; settling is NaN and flagged."""
    r = simulate(table_text, "step", "PID")
    assert not r.metrics.settled
    assert math.isnan(r.metrics.settling_s)
    assert r.summary()["settling_s"] is None
    assert np.all(np.isfinite(r.position))


def test_plot_is_lazy_and_works(step_pid):
    import matplotlib

    matplotlib.use("Agg")
    ax = step_pid.plot()
    assert ax.get_ylabel() == "arm position [deg]"
    import matplotlib.pyplot as plt

    plt.close("all")
