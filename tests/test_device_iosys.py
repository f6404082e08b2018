"""ParameterTable.to_iosys: the fitted device as a python-control system, continuous and discrete."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from mrid.exceptions import ExtrapolationError, InputError  # noqa: E402
from mrid.tables import ParameterTable  # noqa: E402
from test_device import _table  # noqa: E402

ETA = 190.0  # Spencer et al. (1997)'s filter rate [1/s]
#: the integrator settings docs/api.md and mrid.device.to_iosys document for 1 % (max_step: the sampling period)
SOLVER = {"solve_ivp_method": "LSODA", "solve_ivp_kwargs": {"rtol": 1e-6, "atol": 1e-9, "max_step": 1e-3}}
MODELS = ["bouc-wen", "bouc-wen-n", "dahl", "bingham", "tanh", "spencer"]


def _inputs(model, n=2001, dt=1e-3):
    t = np.arange(n) * dt
    amp = 0.01 if model == "spencer" else 0.05
    x = amp * np.sin(2 * np.pi * t)
    v = amp * 2 * np.pi * np.cos(2 * np.pi * t)
    return t, x, v, 0.5 + 0.4 * np.sin(3 * t)


def _rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


def _delayed_reference(table, t, x, v, cur, **options):
    """What the discrete system gives from X0 = 0: simulate with the command of sample k held over
    the step to k + 1, after one step of length dt from rest at displacement 0 and 0 A."""
    dt = t[1] - t[0]
    return table.simulate(np.r_[t[0] - dt, t], np.r_[0.0, x], np.r_[0.0, 0.0, cur[:-1]], velocity=np.r_[0.0, v],
                          **options)[1:]


@pytest.mark.parametrize("eta", [None, ETA])
@pytest.mark.parametrize("model", MODELS)
def test_continuous_response_matches_simulate_within_one_percent(model, eta):
    table = _table(model)
    sys = table.to_iosys(name="mr", command_filter=eta)
    assert sys.input_labels == ["displacement", "velocity", "current"]
    assert sys.output_labels == ["load"]
    states = {"spencer": ["y", "z"], "bingham": [], "tanh": []}.get(model, ["z"])
    assert sys.state_labels == states + (["command_filtered"] if eta else [])
    t, x, v, cur = _inputs(model)
    x0 = {"spencer": [x[0], 0.0]}.get(model, [0.0] * len(states)) + ([cur[0]] if eta else [])
    resp = control.input_output_response(sys, t, [x, v, cur], X0=x0, **SOLVER)
    # python-control interpolates the command linearly between samples, mrid holds it: O(dt)
    assert _rms(np.ravel(resp.outputs), table.simulate(t, x, cur, velocity=v, command_filter=eta)) <= 0.01


@pytest.mark.parametrize("model", MODELS)
def test_discrete_response_equals_simulate_with_the_held_command(model):
    table = _table(model)
    t, x, v, cur = _inputs(model, 1001)
    sys = table.to_iosys(dt=t[1], command_filter=ETA)
    assert sys.isdtime(strict=True) and sys.dt == t[1]
    assert sys.state_labels[:3] == ["displacement_last", "command_held", "command_filtered"]
    resp = control.input_output_response(sys, t, [x, v, cur])
    ref = _delayed_reference(table, t, x, v, cur, command_filter=ETA)
    np.testing.assert_allclose(np.ravel(resp.outputs), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # the last state is the device after the last step, with the last command held
    assert resp.states[1, -1] == cur[-2] and resp.states[0, -1] == x[-2]


def test_discrete_command_state_outside_the_table_is_refused():
    g = np.array([1.0, 2.0])
    table = ParameterTable("bingham", [0.2, 1.0], {"f_c": 2.0 * g, "c0": 0.3 * g, "f0": [0.0] * 2,
                                                   "v_smooth": [0.02] * 2})
    t, x, v, cur = _inputs("bingham", 11)
    sys = table.to_iosys(dt=t[1])
    with pytest.raises(ExtrapolationError, match="current 0 A is outside the table's range"):
        control.input_output_response(sys, t, [x, v, cur])  # X0 = 0 holds 0 A
    resp = control.input_output_response(sys, t, [x, v, cur], X0=[0.0, 0.5])
    assert np.all(np.isfinite(resp.outputs))
    with pytest.raises(InputError, match="dt must be a sampling period > 0"):
        table.to_iosys(dt=0.0)


# ---- force feedback: a controller that reads the load sets the current ------------------


def _law(dt):
    """current = clip(0.5 + 0.2 (ref - load) sign(ref), 0, 1) [A]: more current for more |load|."""
    def out(t, s, u, p):
        return [min(max(0.5 + 0.2 * (u[1] - u[0]) * np.sign(u[1]), 0.0), 1.0)]
    return control.nlsys(None, out, inputs=["load", "load_ref"], outputs=["current"], name="law", dt=dt)


def _loop(device, law):
    return control.interconnect([device, law], inplist=["displacement", "velocity", "load_ref"],
                                outlist=["load", "current"])


def test_force_feedback_with_the_command_filter_closes_in_both_forms():
    table = _table("bouc-wen")
    t, x, v, _ = _inputs("bouc-wen")
    dt, eta = t[1], 100.0
    ref = table.simulate(t, x, 0.5 + 0.4 * np.sin(3 * t), velocity=v, command_filter=eta)  # a reachable load
    discrete = control.input_output_response(_loop(table.to_iosys("mr", dt=dt, command_filter=eta), _law(dt)),
                                             t, [x, v, ref])
    # the same loop by hand: the current computed from the load of sample k acts over the next step
    dev = table.device(command_filter=eta)
    dev.step(0.0, 0.0, 0.0, 0.0)  # at rest, the filter at 0 A (the discrete system's X0 = 0)
    held, hand = 0.0, np.empty_like(t)
    for k in range(t.size):
        hand[k] = dev.step(x[k], v[k], held, dt)
        held = min(max(0.5 + 0.2 * (ref[k] - hand[k]) * np.sign(ref[k]), 0.0), 1.0)
    np.testing.assert_allclose(discrete.outputs[0], hand, rtol=0, atol=1e-9 * np.abs(hand).max())
    # continuous: the load depends on the filter's state, not on the current input
    continuous = control.input_output_response(_loop(table.to_iosys("mr", command_filter=eta), _law(None)),
                                               t, [x, v, ref], **SOLVER)
    assert _rms(continuous.outputs[0], discrete.outputs[0]) <= 0.01
    # the feedback tracks the load better than the constant mean current
    assert _rms(continuous.outputs[0], ref) <= 0.5 * _rms(table.simulate(t, x, 0.5, velocity=v), ref)
    # without a filter the current feeds the load directly: python-control's algebraic loop
    with pytest.raises(RuntimeError, match="algebraic loop"):
        control.input_output_response(_loop(table.to_iosys("mr"), _law(None)), t, [x, v, ref], **SOLVER)
