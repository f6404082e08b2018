"""Physics of the arm: rest, stiction, passivity of the dissipative Eq. 4, literal Eq. 4."""

from __future__ import annotations

import numpy as np
import pytest

from mrid.exceptions import SimulationError
from mrid.validation import Controller, simulate, step
from mrid.validation.plant import hysteretic_energy

MOTOR_OFF = {"kp": 0.0, "ki": 0.0, "kd": 0.0, "friction_comp_gain": 0.0}


def _free_run(table, v0, eq4, duration=1.0, dt=1e-4):
    return simulate(table, step(target_deg=0.0, duration=duration), Controller("PID", **MOTOR_OFF),
                    initial_velocity=v0, eq4=eq4, dt=dt)


def _arm_energy(resp, table):
    """Kinetic energy plus the Bouc-Wen storage function at 0 A [J]."""
    p = {k: float(v[0]) for k, v in table.parameters_at([0.0]).items()}
    u = hysteretic_energy(resp.hysteretic, p["alpha"], p["A"], p["beta"], p["gamma"])
    return 0.5 * resp.case.arm.inertia * resp.velocity**2 + u


@pytest.mark.parametrize("mode", ["PID", "PID+VD", "PID+IVD"])
def test_uncontrolled_arm_at_rest_stays_at_rest(table_text, mode):
    resp = simulate(table_text, step(target_deg=0.0, duration=1.0), Controller(mode, **MOTOR_OFF))
    assert np.all(resp.position == 0.0)
    assert np.all(resp.velocity == 0.0)
    assert np.all(resp.gearbox_torque == 0.0)
    assert resp.metrics.motor_energy == 0.0


def test_stiction_holds_a_small_torque(table_text):
    """A constant motor torque below T_f/gear does not move the arm (Coulomb stiction)."""
    tf = 0.05
    # kp on a constant error of 1 rad gives a constant motor torque kp [N*m]
    ctl = Controller("PID", kp=0.9 * tf / 5.0, ki=0.0, kd=0.0, friction_comp_gain=0.0)
    resp = simulate(table_text, step(target_deg=57.29577951308232, duration=0.5), ctl)
    assert np.all(resp.velocity == 0.0)
    ctl = Controller("PID", kp=1.5 * tf / 5.0, ki=0.0, kd=0.0, friction_comp_gain=0.0)
    resp = simulate(table_text, step(target_deg=57.29577951308232, duration=0.5), ctl)
    assert resp.position[-1] > 0.0


@pytest.mark.parametrize("v0", [1.0, -1.0, 0.3, -3.0])
def test_dissipative_form_never_increases_arm_energy(table_text, v0):
    resp = _free_run(table_text, v0, "dissipative")
    energy = _arm_energy(resp, table_text)
    e0 = energy[0]
    assert np.all(np.diff(energy) <= 1e-9 * e0)
    assert energy[-1] < 0.5 * e0  # it does dissipate


def test_literal_form_injects_energy(table_text):
    """Eq. 4 as printed pushes the arm along its motion when T_VD < 0 and dphi/dt < 0."""
    resp = _free_run(table_text, -1.0, "literal", duration=0.3)
    energy = _arm_energy(resp, table_text)
    assert energy[-1] > 2.0 * energy[0]
    assert np.count_nonzero(np.diff(energy) > 0.0) > 0.9 * energy.size
    # the dissipative form from the same state loses energy
    resp = _free_run(table_text, -1.0, "dissipative", duration=0.3)
    assert _arm_energy(resp, table_text)[-1] < energy[0]


def test_literal_form_runs_away_and_is_reported(table_text):
    with pytest.raises(SimulationError, match="diverged"):
        simulate(table_text, step(target_deg=0.0, duration=5.0), Controller("PID", **MOTOR_OFF),
                 initial_velocity=-1.0, eq4="literal", max_position=10.0)


@pytest.mark.parametrize("scenario", ["step", "pick-and-place"])
def test_closed_loop_gearbox_torque_is_the_tables_model_on_the_same_path(table_text, scenario):
    """The validator's gearbox is ``table.model(I)``: its torque on the arm's own path, sample by sample."""
    current = 0.5
    resp = simulate(table_text, scenario, "PID+IVD", current_small=current, current_large=current)
    assert np.all(resp.current == current)
    assert np.ptp(resp.position) > 0.1  # the arm moved
    model = table_text.model(current)
    expected = model.torque(resp.time, resp.position, resp.velocity)
    scale = float(np.max(np.abs(expected)))
    np.testing.assert_allclose(resp.gearbox_torque, expected, rtol=0, atol=1e-9 * scale)
