"""mrid.device: a table's model under a current history, stepped, inverted."""

import math

import numpy as np
import pytest
from numba import njit

from mrid.device import CoilLag
from mrid.exceptions import ComputationError, ExtrapolationError, InputError, ModelError, TableError
from mrid.models import BoucWen, Dahl, spencer_1997_params
from mrid.tables import ParameterTable, seed_table

CURRENTS = np.array([0.0, 0.5, 1.0])


def _table(model: str) -> ParameterTable:
    """A three-current table of each model, per-current parameters growing with current."""
    g = 1.0 + 2.0 * CURRENTS
    if model == "bouc-wen":
        v = {"alpha": 100.0 * g, "c": 0.1 * g, "A": [1.0] * 3, "beta": [400.0] * 3, "gamma": [300.0] * 3,
             "n": [2.0] * 3}
        return ParameterTable(model, CURRENTS, v)
    if model == "bouc-wen-n":
        v = {"alpha": 100.0 * g, "c": 0.1 * g, "A": [1.0] * 3, "beta": [400.0] * 3, "gamma": [300.0] * 3,
             "n": [1.5] * 3}
        return ParameterTable("bouc-wen", CURRENTS, v)
    if model == "bouc-wen-shape":  # shape parameters vary with current too
        v = {"alpha": 100.0 * g, "c": 0.1 * g, "A": [1.0, 1.2, 1.5], "beta": [400.0, 500.0, 700.0],
             "gamma": [300.0, 250.0, 200.0], "n": [2.0] * 3}
        return ParameterTable("bouc-wen", CURRENTS, v)
    if model == "spencer":
        rows = [spencer_1997_params(u) for u in CURRENTS]
        return ParameterTable(model, CURRENTS, {k: [r[k] for r in rows] for k in rows[0]}, kind="linear")
    if model == "dahl":
        v = {"k": [50.0] * 3, "c": 0.2 * g, "f_d": 2.0 * g, "f0": [0.1] * 3, "sigma": [80.0] * 3}
        return ParameterTable(model, CURRENTS, v)
    if model == "bingham":
        v = {"f_c": 2.0 * g, "c0": 0.3 * g, "f0": [0.05] * 3, "v_smooth": [0.02] * 3}
        return ParameterTable(model, CURRENTS, v)
    v = {"c": 0.2 * g, "k": [10.0] * 3, "alpha": 1.5 * g, "beta": [8.0] * 3, "delta": [0.4] * 3, "f0": [0.0] * 3}
    return ParameterTable("tanh", CURRENTS, v)


MODELS = ["bouc-wen", "bouc-wen-n", "bouc-wen-shape", "spencer", "dahl", "bingham", "tanh"]


def _record(model: str, n: int = 2001):
    t = np.linspace(0.0, 2.0, n)
    amp = 0.01 if model == "spencer" else 0.05
    x = amp * np.sin(2 * np.pi * t) + 0.3 * amp * np.sin(5 * np.pi * t + 0.3)
    v = np.gradient(x, t, edge_order=2)
    return t, x, v


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("current", [0.0, 0.35, 1.0])
def test_simulate_at_constant_current_equals_model_torque(model, current):
    table = _table(model)
    t, x, v = _record(model)
    expected = table.model(current).torque(t, x, velocity=v)
    assert _rel(table.simulate(t, x, current, velocity=v), expected) <= 1e-9
    # a current array at one value is the same as the scalar
    assert _rel(table.simulate(t, x, np.full(t.size, current), velocity=v), expected) <= 1e-9


def _stepped(t):
    return np.where(t < 0.6, 0.2, np.where(t < 1.3, 0.9, 0.45))


def _per_segment(table, t, x, v, cur, segment):
    """Reference: each constant-current segment run by the models' public API from the last state.

    ``segment(params, t, x, v, z0) -> (load, z_end)`` over the samples of a segment and the
    one before it.
    """
    ref = np.empty_like(x)
    start, z = 0, 0.0
    for end in [*(np.flatnonzero(np.diff(cur)) + 1), t.size]:
        s = max(start - 1, 0)
        load, z = segment(table.at(cur[start]), t[s:end], x[s:end], v[s:end], z)
        ref[start:end] = load[start - s:]
        start = end
    return ref


def _bouc_wen_segment(p, t, x, v, z0):
    m = BoucWen(**p)
    return m.torque(t, x, velocity=v, z0=z0), m.z(x, z0=z0)[-1]


def _dahl_segment(p, t, x, v, z0):
    _, basis = Dahl.design(t, x, v, state0=[z0], sigma=p["sigma"])
    return Dahl(**p).torque(t, x, v, state0=[z0]), basis[-1, 2]


@pytest.mark.parametrize(("model", "segment"), [("bouc-wen-shape", _bouc_wen_segment), ("dahl", _dahl_segment)])
def test_simulate_under_a_stepped_current_equals_a_per_segment_reference(model, segment):
    table = _table(model)
    t, x, v = _record(model)
    cur = _stepped(t)
    ref = _per_segment(table, t, x, v, cur, segment)
    assert _rel(table.simulate(t, x, cur, velocity=v), ref) <= 1e-12


def test_spencer_under_a_stepped_current_matches_an_independent_ode_solution():
    from scipy.integrate import solve_ivp

    table = _table("spencer")
    t, x, v = _record("spencer")
    cur = _stepped(t)
    F = table.simulate(t, x, cur, velocity=v)
    # Radau on the continuous model, the displacement linear between samples
    def rhs(tau, s):
        k = min(max(int(np.searchsorted(t, tau, side="right")), 1), t.size - 1)
        p = table.at(cur[k])
        vel = (x[k] - x[k - 1]) / (t[k] - t[k - 1])
        xx = x[k - 1] + vel * (tau - t[k - 1])
        y, z = s
        ydot = (p["alpha"] * z + p["c0"] * vel + p["k0"] * (xx - y)) / (p["c0"] + p["c1"])
        r = vel - ydot
        return [ydot, -p["gamma"] * abs(r) * z * abs(z) - p["beta"] * r * z * z + p["A"] * r]
    sol = solve_ivp(rhs, (t[0], t[-1]), [x[0], 0.0], method="Radau", t_eval=t, rtol=1e-9, atol=1e-12,
                    max_step=t[1] - t[0])
    y, z = sol.y
    p = table.parameters_at(cur)
    ref = p["c1"] * (p["alpha"] * z + p["c0"] * v + p["k0"] * (x - y)) / (p["c0"] + p["c1"]) + p["k1"] * (x - p["x0"])
    assert _rel(F, ref) <= 1e-5


def _step_through(device, t, x, v, cur):
    out = np.empty_like(x)
    for k in range(x.size):
        out[k] = device.step(x[k], v[k], cur[k], t[k] - t[k - 1] if k else 0.0)
    return out


@pytest.mark.parametrize("eta", [None, 190.0])
@pytest.mark.parametrize("model", MODELS)
def test_stepping_sample_by_sample_equals_simulate(model, eta):
    table = _table(model)
    t, x, v = _record(model)
    cur = 0.5 + 0.45 * np.sin(3.0 * t)  # a new current every sample
    device = table.device(displacement=x[0], command_filter=eta)
    ref = table.simulate(t, x, cur, velocity=v, command_filter=eta)
    assert _rel(_step_through(device, t, x, v, cur), ref) <= 1e-9
    if eta is not None:  # the filter's state is the device's: it lags the command
        assert device.state["current"] != cur[-1]
        assert _rel(ref, table.simulate(t, x, cur, velocity=v)) > 1e-3


@pytest.mark.parametrize("model", ["bouc-wen-shape", "spencer", "dahl"])
def test_a_table_filter_is_the_default_of_simulate_step_and_iosys(model):
    base = _table(model)
    table = ParameterTable.from_dict({**base.to_dict(), "command_filter": {"eta": 50.0, "eta_stderr": 2.0}})
    assert table.command_filter == 50.0 and table.command_filter_stderr == 2.0
    t, x, v = _record(model)
    cur = _stepped(t)
    ref = base.simulate(t, x, cur, velocity=v, command_filter=50.0)
    np.testing.assert_array_equal(table.simulate(t, x, cur, velocity=v), ref)
    assert _rel(_step_through(table.device(displacement=x[0]), t, x, v, cur), ref) <= 1e-9
    assert table.to_iosys().state_labels[-1] == "command_filtered"
    np.testing.assert_array_equal(table.simulate(t, x, cur, velocity=v, command_filter=math.inf),
                                  base.simulate(t, x, cur, velocity=v))  # inf: no filter
    with pytest.raises(InputError, match="command_filter must be a rate eta > 0"):
        table.simulate(t, x, cur, command_filter=0.0)
    with pytest.raises(TableError, match="command_filter eta must be > 0"):
        ParameterTable.from_dict({**base.to_dict(), "command_filter": {"eta": -1.0}})


def test_the_filter_is_exact_for_a_step_command():
    # Bingham is memoryless and its laws on two currents are linear: the load at sample i is
    # f_c(u) sgn(v) + c0(u) v + f0 with u(t) = c (1 - exp(-eta (t - t_on))) exactly
    g = np.array([1.0, 3.0])
    table = ParameterTable("bingham", [0.0, 1.0], {"f_c": 2.0 * g, "c0": 0.3 * g, "f0": [0.05] * 2,
                                                  "v_smooth": [0.0] * 2})
    t = np.linspace(0.0, 0.2, 2001)
    x, v = 0.01 * t + 0.001 * np.sin(30 * t), 0.01 + 0.03 * np.cos(30 * t)
    eta, c, j = 40.0, 0.8, 500  # the command is c from sample j on: over the step from t[j - 1]
    cmd = np.where(np.arange(t.size) >= j, c, 0.0)
    u = np.where(t >= t[j], c * -np.expm1(-eta * (t - t[j - 1])), 0.0)
    ref = (2.0 + 4.0 * u) * np.sign(v) + (0.3 + 0.6 * u) * v + 0.05
    load = table.simulate(t, x, cmd, velocity=v, command_filter=eta)
    np.testing.assert_allclose(load, ref, rtol=1e-13, atol=1e-13)
    dev = table.device(command_filter=eta, displacement=x[0])
    np.testing.assert_allclose(_step_through(dev, t, x, v, cmd), ref, rtol=1e-13, atol=1e-13)
    assert dev.state["current"] == pytest.approx(c * -np.expm1(-eta * (t[-1] - t[j - 1])), rel=1e-13)


def _spencer_with_a_dipping_gamma():
    """A Spencer table whose gamma at its four currents is positive, but whose poly2 and poly3
    laws of gamma (the symmetric values lie on one parabola) go below 0 between 1/3 and 2/3 A."""
    cur = np.array([0.0, 1 / 3, 2 / 3, 1.0])
    rows = [spencer_1997_params(u) for u in cur]
    values = {k: [r[k] for r in rows] for k in rows[0]}
    values["gamma"] = [3e6, 1e5, 1e5, 3e6]
    return ParameterTable("spencer", cur, values, kind="linear"), values


@pytest.mark.parametrize("method", ["poly2", "poly3"])
def test_a_polynomial_law_leaving_the_admissible_set_is_refused_everywhere(method):
    table, values = _spencer_with_a_dipping_gamma()  # pchip (the default) keeps gamma > 0
    t, x, v = _record("spencer", 201)
    message = (r"parameter 'gamma' = -2\d{4}\.\d+ is outside its bounds \[0, .* at 0\.36\d* A "
               rf"\(current law '{method}'")
    with pytest.raises(ModelError, match=message):
        table.simulate(t, x, 0.5, method=method)
    with pytest.raises(ModelError, match=message):
        table.simulate(t, x, np.full(t.size, 0.1), method=method)  # anywhere: the law is checked, not the samples
    with pytest.raises(ModelError, match=message):
        table.device(method=method).step(0.001, 0.01, 0.5, 1e-3)
    with pytest.raises(ModelError, match=message):
        table.to_iosys(method=method)
    with pytest.raises(TableError, match=message):
        ParameterTable("spencer", table.currents, values, kind="linear", method=method)
    with pytest.raises(ComputationError, match="gamma at 0.5 A is -262500"):  # what table.model says
        table.model(0.5, method=method)
    assert np.all(np.isfinite(table.simulate(t, x, 0.5)))


@pytest.mark.parametrize("model", ["bouc-wen", "dahl", "bingham", "tanh"])
def test_stepping_at_a_stepped_current_equals_simulate(model):
    table = _table(model)
    t, x, v = _record(model)
    cur = _stepped(t)
    device = table.device(displacement=x[0])
    assert _rel(_step_through(device, t, x, v, cur), table.simulate(t, x, cur, velocity=v)) <= 1e-12


def test_spencer_stepped_at_constant_current_agrees_to_the_integrator_tolerance():
    # the adaptive integrator restarts at every device step: agreement to its tolerance, not bitwise
    table = _table("spencer")
    t, x, v = _record("spencer")
    device = table.device(displacement=x[0])
    cur = np.full(t.size, 0.5)
    assert _rel(_step_through(device, t, x, v, cur), table.simulate(t, x, cur, velocity=v)) <= 1e-7


def test_state_reset_and_copy():
    table = _table("bouc-wen")
    t, x, v = _record("bouc-wen")
    dev = table.device(displacement=x[0])
    assert dev.state == {"displacement": x[0], "current": pytest.approx(math.nan, nan_ok=True), "z": 0.0}
    for k in range(1, 500):
        dev.step(x[k], v[k], 0.7, t[k] - t[k - 1])
    z = BoucWen(**table.at(0.7)).z(x[:500])[-1]
    assert dev.state["z"] == pytest.approx(z, rel=1e-12)
    assert dev.state["displacement"] == x[499] and dev.state["current"] == 0.7
    twin = dev.copy()
    a = dev.step(x[500], v[500], 0.7, t[1])
    assert twin.state["displacement"] == x[499]  # the copy did not move
    assert twin.step(x[500], v[500], 0.7, t[1]) == a
    dev.reset(0.02)
    assert dev.state["z"] == 0.0 and dev.state["displacement"] == 0.02
    sp = _table("spencer").device(displacement=0.01)
    assert sp.state["y"] == 0.01 and sp.state["z"] == 0.0


def test_coil_lag_is_the_exact_first_order_response():
    table = _table("bouc-wen")
    t = np.linspace(0.0, 0.1, 1001)
    x = 0.02 * t
    cmd = np.ones_like(t)
    coil = CoilLag(tau=0.02, initial=0.0)
    lagged = coil.apply(t, cmd)
    # the command 1 A applies from sample 0 on: I(t) = 1 - exp(-t/tau) at the samples
    np.testing.assert_allclose(lagged[1:], 1.0 - np.exp(-t[1:] / 0.02), rtol=1e-12)
    np.testing.assert_allclose(table.simulate(t, x, cmd, coil=coil), table.simulate(t, x, lagged), rtol=1e-14)
    with pytest.raises(InputError, match="tau"):
        CoilLag(tau=0.0)


def test_out_of_range_currents_are_refused_unless_asked():
    table = _table("bouc-wen")
    t, x, v = _record("bouc-wen")
    cur = np.where(t < 1.0, 0.5, 1.4)
    with pytest.raises(ExtrapolationError, match=r"1.4 A is outside the table's range \[0, 1\] A"):
        table.simulate(t, x, cur)
    with pytest.raises(ExtrapolationError, match="outside"):
        table.device().step(0.01, 0.1, -0.2, 1e-3)
    np.testing.assert_array_equal(table.simulate(t, x, cur, clamp=True),
                                  table.simulate(t, x, np.minimum(cur, 1.0)))
    # extrapolation continues the law (pchip's end cubic), as model() does
    F = table.simulate(t, x, 1.4, out_of_range="extrapolate", velocity=v)
    ref = table.model(1.4, out_of_range="extrapolate").torque(t, x, velocity=v)
    assert _rel(F, ref) <= 1e-9
    with pytest.raises(InputError, match="current has shape"):
        table.simulate(t, x, [0.1, 0.2])
    with pytest.raises(InputError, match="dt must be >= 0"):
        table.device().step(0.0, 0.0, 0.5, -1e-3)


@pytest.mark.parametrize("method", ["linear", "pchip", "poly1", "poly2"])
def test_every_current_law_matches_the_table(method):
    table = seed_table().with_options(method=method)
    t, x, v = _record("bouc-wen")
    for current in (0.1, 0.45, 0.95):
        ref = table.model(current).torque(t, x, velocity=v)
        assert _rel(table.simulate(t, x, current, velocity=v), ref) <= 1e-9
    with pytest.raises(InputError, match="exp-sat"):
        seed_table().with_options(method="exp-sat").device()


@pytest.mark.parametrize(("model", "eta"), [(m, None) for m in ("bouc-wen", "bouc-wen-shape", "spencer", "dahl",
                                                                  "bingham", "tanh")]
                         + [("bouc-wen", 190.0), ("spencer", 190.0)])
def test_current_for_recovers_the_current_that_produced_a_load(model, eta):
    table = _table(model)
    t, x, v = _record(model, 401)
    cur = 0.5 + 0.45 * np.sin(5.0 * t)
    dev = table.device(displacement=x[0], command_filter=eta)  # with a filter: the command, not u
    errors = []
    for k in range(1, x.size):
        dt = t[k] - t[k - 1]
        probe = dev.copy()
        load = dev.step(x[k], v[k], cur[k], dt)
        if abs(v[k]) < 0.05 * np.max(np.abs(v)):
            continue  # near reversal the load hardly depends on the current
        state = dict(probe.state)
        found = probe.current_for(load, x[k], v[k], dt)
        assert probe.state == pytest.approx(state, nan_ok=True)  # the state did not advance
        errors.append(abs(found - cur[k]))
    assert max(errors) <= 1e-3


def test_current_for_an_unreachable_load_returns_the_nearest_bound():
    table = _table("bouc-wen")
    dev = table.device()
    dev.step(0.01, 0.2, 0.5, 0.01)
    assert dev.current_for(1e6, 0.011, 0.2, 1e-3) == 1.0
    assert dev.current_for(-1e6, 0.011, 0.2, 1e-3) == 0.0  # moving forward: the load cannot be that negative
    assert dev.current_for(1e6, 0.011, 0.2, 1e-3, bounds=(0.1, 0.6)) == 0.6
    sp = _table("spencer").device()
    assert sp.current_for(1e9, 0.001, 0.1, 1e-3) == 1.0
    with pytest.raises(InputError, match="bounds"):
        dev.current_for(1.0, 0.0, 0.0, 1e-3, bounds=(1.0, 0.0))


def test_table_current_for_tracks_a_load_along_a_trajectory():
    table = _table("bouc-wen")
    t, x, v = _record("bouc-wen", 1001)
    cur = 0.5 + 0.45 * np.sin(5.0 * t)
    load = table.simulate(t, x, cur, velocity=v)
    found = table.current_for(t, x, load, velocity=v)
    moving = np.abs(v) > 0.05 * np.max(np.abs(v))
    assert np.max(np.abs(found - cur)[moving]) <= 1e-3
    # the currents found reproduce the load everywhere (also near reversals)
    assert _rel(table.simulate(t, x, found, velocity=v), load) <= 1e-6


@njit
def _users_loop(step, model_step, head, state, p_state, p_out, knots, coef, vary, eta, t, x, v, cur):
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        dt = t[k] - t[k - 1] if k > 0 else 0.0
        out[k] = step(model_step, head, state, p_state, p_out, knots, coef, vary, x[k], v[k], cur[k], eta, dt)
    return out


def test_the_compiled_step_runs_in_a_users_numba_loop():
    table = _table("bouc-wen-shape")
    t, x, v = _record("bouc-wen")
    cur = 0.5 + 0.45 * np.sin(3.0 * t)
    dev = table.device(displacement=x[0])
    out = _users_loop(*dev.compiled, t, x, v, cur)
    np.testing.assert_allclose(out, table.simulate(t, x, cur, velocity=v), rtol=0, atol=1e-12)
    assert dev.state["displacement"] == x[-1]  # the compiled arrays are the device's
