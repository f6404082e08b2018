"""Adding a model touches only models/: toy models registered here are fitted by the unchanged fitter
and, through their own compiled step, simulated, stepped, inverted and run in python-control."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import carray, njit

from mrid.exceptions import ModelError
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet
from mrid.models import MODELS, BoucWen, HysteresisModel, ParameterSpec, SearchTransform, register_model, step_cfunc


class LogScale(SearchTransform):
    """v_s > 0 searched in log(v_s), with a start grid over six decades."""

    params = ("v_s",)
    coordinates = ("log_v_s",)
    labels = ("v_s",)
    scales = (1.0,)

    def bounds(self, specs, x_scale):
        return [(math.log(specs["v_s"].lower), math.log(specs["v_s"].upper))]

    def to_values(self, u, x_scale):
        return (math.exp(u[0]),)

    def from_values(self, values, x_scale):
        return (math.log(values[0]),)

    def grid(self, bounds):
        return [(math.log(v),) for v in np.logspace(-3, 2, 6)]


class SmoothCoulomb(HysteresisModel):
    """T = c*v + f_c*g*tanh(v/v_s): a smoothed Coulomb friction with a gauge factor g."""

    name = "toy-smooth-coulomb"
    parameters = (
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("f_c", "N*m", 1.0, 0.0, 1e9, 1.0, True, "friction torque per unit g"),
        ParameterSpec("g", "1", 1.0, 1e-6, 1e6, 1.0, False, "gauge factor (only f_c*g is identifiable)"),
        ParameterSpec("v_s", "rad/s", 1.0, 1e-2, 1e4, 1.0, False, "velocity of the tanh transition"),
    )
    linear = ("c", "f_c")
    gauge = {"g": 1.0}
    search = (LogScale(),)
    invariant_units = {"friction_torque": "N*m"}

    @classmethod
    def invariants_of(cls, params):
        return {"friction_torque": np.asarray(params["f_c"]) * np.asarray(params["g"])}

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):
        return p["c"] * v + p["f_c"] * p["g"] * np.tanh(v / p["v_s"])

    @classmethod
    def design(cls, time, displacement, velocity=None, **nonlinear_params):
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        return np.zeros(x.shape[0]), np.column_stack([v, p["g"] * np.tanh(v / p["v_s"])])


@pytest.fixture
def toy():
    register_model(SmoothCoulomb)
    try:
        yield SmoothCoulomb
    finally:
        MODELS.pop(SmoothCoulomb.name, None)


def _loops(truth, currents=(0.0, 1.0), noise=0.005, seed=4):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 1e-3)
    x = 0.2 * np.sin(2 * np.pi * t)
    v = 0.2 * 2 * np.pi * np.cos(2 * np.pi * t)
    recs = []
    for k, i in enumerate(currents):
        y = truth["c"][k] * v + truth["f_c"][k] * np.tanh(v / truth["v_s"])
        recs.append(LoopRecord(t, x, y + rng.normal(0, noise * np.abs(y).max(), t.size), i, test=f"r{k}",
                               velocity=v, frequency=1.0))
    return RecordSet(recs)


def test_registered_toy_model_is_fitted_by_its_own_hooks(toy):
    truth = {"c": [0.2, 0.5], "f_c": [2.0, 6.0], "v_s": 0.03}
    res = fit_global(_loops(truth), toy.name)
    assert res.success
    assert res.fixed == {"g": 1.0}  # the model's gauge, applied by the fitter
    np.testing.assert_allclose(res.values["f_c"], truth["f_c"], rtol=0.01)
    np.testing.assert_allclose(res.values["c"], truth["c"], rtol=0.05)
    np.testing.assert_allclose(res.values["v_s"], truth["v_s"], rtol=0.05)
    inv = res.invariants()
    np.testing.assert_allclose(inv["friction_torque"]["value"], res.values["f_c"], rtol=1e-12)
    # f_c is linear and g fixed: the invariant's error is f_c's own
    np.testing.assert_allclose(inv["friction_torque"]["stderr"], res.stderr["f_c"], rtol=1e-4)
    table = res.table()
    assert table.model(0.5).params["v_s"] == pytest.approx(res.values["v_s"][0])


def test_toy_model_at_its_search_bound_is_reported_by_its_label(toy):
    # a sharp Coulomb device (transition at 1e-4 rad/s): v_s runs to its lower bound 1e-2 rad/s
    t = np.arange(0.0, 3.0, 1e-3)
    x = 0.2 * np.sin(2 * np.pi * t)
    v = 0.2 * 2 * np.pi * np.cos(2 * np.pi * t)
    y = 0.3 * v + 2.0 * np.tanh(v / 1e-4)
    rec = LoopRecord(t, x, y + np.random.default_rng(1).normal(0, 1e-3, t.size), 0.0, velocity=v, frequency=1.0)
    res = fit_global(RecordSet([rec]), toy.name)
    assert res.at_bounds == ("v_s",)
    assert "v_s is at a bound of its search range" in res.warnings


def test_register_model_refuses_a_taken_name(toy):
    class Other(SmoothCoulomb):
        pass

    with pytest.raises(ModelError, match="taken by SmoothCoulomb"):
        register_model(Other)
    with pytest.raises(ModelError, match="not a HysteresisModel"):
        register_model(dict)
    assert MODELS["bouc-wen"] is BoucWen


# ---- a toy with a state, through every path (issue 20) --------------------------------------


@njit(inline="always")
def _relax(z, xa, xb, lam, dt):
    """z after dt [s] under dz/dt = lam (x - z), x linear from xa to xb: exact."""
    a = lam * dt
    if not a > 0.0:
        return z
    g = -math.expm1(-a)  # 1 - exp(-a)
    return xb - (xb - xa) * g / a + (z - xa) * (1.0 - g)


@njit
def _z_path(t, x, lam, z0):
    out = np.empty_like(x)
    z = z0
    for i in range(x.shape[0]):
        if i > 0:
            z = _relax(z, x[i - 1], x[i], lam, t[i] - t[i - 1])
        out[i] = z
    return out


def _relaxing_step(sp, qs, qo, x_prev, x, v, dt):
    # step_parameters ("c", "k", "lam"); state (z,)
    s = carray(sp, 1)
    ps = carray(qs, 3)
    po = carray(qo, 3)
    s[0] = _relax(s[0], x_prev, x, ps[2], dt)
    return po[0] * v + po[1] * s[0]


class RelaxingSpring(HysteresisModel):
    """T = c*v + k*z, dz/dt = lam*(x - z): a viscous term and a spring on a relaxing displacement."""

    name = "toy-relaxing-spring"
    parameters = (
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("k", "N*m/rad", 1.0, 0.0, 1e9, 1.0, True, "stiffness of the relaxing spring"),
        ParameterSpec("lam", "1/s", 5.0, 1e-2, 1e3, 1.0, False, "relaxation rate of z"),
    )
    linear = ("c", "k")
    state_names = ("z",)
    step_parameters = ("c", "k", "lam")

    @classmethod
    def step_kernel(cls):
        return _STEP[0]

    @classmethod
    def state_rates(cls, params, state, displacement, velocity):
        return np.array([params["lam"] * (displacement - state[0])])

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):
        return p["c"] * v + p["k"] * _z_path(t, x, p["lam"], float(state0[0]))

    @classmethod
    def design(cls, time, displacement, velocity=None, **nonlinear_params):
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        return np.zeros(x.shape[0]), np.column_stack([v, _z_path(t, x, p["lam"], 0.0)])


_STEP: list = []  # compiled when a test first asks for it


@pytest.fixture(scope="module")
def relaxing():
    if not _STEP:
        _STEP.append(step_cfunc(_relaxing_step))
    register_model(RelaxingSpring)
    try:
        yield RelaxingSpring
    finally:
        MODELS.pop(RelaxingSpring.name, None)


TRUTH = {"c": [0.2, 0.5], "k": [3.0, 8.0], "lam": 4.0}


def _sine(n=3001, dt=1e-3):
    t = np.arange(n) * dt
    x = 0.2 * np.sin(2 * np.pi * t)
    return t, x, 0.2 * 2 * np.pi * np.cos(2 * np.pi * t)


@pytest.fixture(scope="module")
def relaxing_table(relaxing):
    t, x, v = _sine()
    rng = np.random.default_rng(7)
    recs = []
    for k, i in enumerate((0.0, 1.0)):
        y = RelaxingSpring(c=TRUTH["c"][k], k=TRUTH["k"][k], lam=TRUTH["lam"]).torque(t, x, v)
        recs.append(LoopRecord(t, x, y + rng.normal(0, 0.002 * np.abs(y).max(), t.size), i, test=f"r{k}",
                               velocity=v, frequency=1.0))
    res = fit_global(RecordSet(recs), relaxing.name)
    assert res.success
    np.testing.assert_allclose(res.values["c"], TRUTH["c"], rtol=0.02)
    np.testing.assert_allclose(res.values["k"], TRUTH["k"], rtol=0.01)
    np.testing.assert_allclose(res.values["lam"], TRUTH["lam"], rtol=0.01)
    return res.table()


def _filtered_step(t, t_on, eta, c0=0.2, c1=0.9):
    """A step command c0 -> c1 from the step that starts at t_on [s], through the filter: exact."""
    return np.where(t > t_on, c1 + (c0 - c1) * np.exp(-eta * np.clip(t - t_on, 0.0, None)), c0)


def test_relaxing_toy_simulates_from_its_own_step(relaxing_table):
    table = relaxing_table
    t, x, v = _sine()
    for current in (0.0, 0.3, 1.0):  # a constant current is the model's own torque
        ref = table.model(current).torque(t, x, velocity=v)
        np.testing.assert_allclose(table.simulate(t, x, current, velocity=v), ref, rtol=0, atol=1e-12)
    # a step command through the filter: the laws are linear (two currents), lam is shared, so
    # the load is c(u) v + k(u) z with u the filter's exact response and z the model's own path
    eta, j = 25.0, 1200
    cmd = np.where(np.arange(t.size) >= j, 0.9, 0.2)
    u = _filtered_step(t, t[j - 1], eta)
    z = _z_path(t, x, table.at(0.0)["lam"], 0.0)
    p = table.parameters_at(u)
    ref = p["c"] * v + p["k"] * z
    load = table.simulate(t, x, cmd, velocity=v, command_filter=eta)
    np.testing.assert_allclose(load, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.abs(load - table.simulate(t, x, cmd, velocity=v)).max() > 0.05 * np.abs(ref).max()  # it lags


def test_relaxing_toy_steps_and_inverts(relaxing_table):
    table = relaxing_table
    t, x, v = _sine()
    cur = 0.5 + 0.45 * np.sin(3.0 * t)
    for eta in (None, 40.0):
        dev = table.device(displacement=x[0], command_filter=eta)
        stepped = [dev.step(x[k], v[k], cur[k], t[k] - t[k - 1] if k else 0.0) for k in range(t.size)]
        ref = table.simulate(t, x, cur, velocity=v, command_filter=eta)
        np.testing.assert_allclose(stepped, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        assert dev.state["z"] == pytest.approx(_z_path(t, x, table.at(0.0)["lam"], 0.0)[-1], rel=1e-12)
    # the inverse: the load of a step recovers its current (unfiltered: the exact linear-law path)
    load = table.simulate(t, x, cur, velocity=v)
    found = table.current_for(t, x, load, velocity=v)
    moving = np.abs(v) > 0.2 * np.abs(v).max()
    assert np.abs(found - cur)[moving].max() <= 1e-6
    # through the filter: the next step's command, the state unchanged
    dev = table.device(displacement=x[0], command_filter=40.0)
    for k in range(1, 400):
        dev.step(x[k], v[k], cur[k], t[k] - t[k - 1])
    before = dev.state
    want = dev.copy().step(x[400], v[400], 0.83, t[1])
    assert dev.current_for(want, x[400], v[400], t[1]) == pytest.approx(0.83, abs=1e-9)
    assert dev.state == before


def test_relaxing_toy_runs_in_python_control(relaxing_table):
    control = pytest.importorskip("control")
    table = relaxing_table
    t, x, v = _sine(1001)
    cur = 0.5 + 0.45 * np.sin(3.0 * t)
    discrete = table.to_iosys(dt=t[1], command_filter=40.0)
    resp = control.input_output_response(discrete, t, [x, v, cur])  # X0 = 0: at rest, command 0 A
    # the discrete system holds the command of sample k over the next step: simulate with the
    # command delayed by one sample, after one step of length dt from the rest at 0 A
    ext = np.r_[-t[1], t]
    ref = table.simulate(ext, np.r_[0.0, x], np.r_[0.0, 0.0, cur[:-1]], velocity=np.r_[0.0, v],
                         command_filter=40.0)[1:]
    np.testing.assert_allclose(np.ravel(resp.outputs), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    continuous = table.to_iosys(command_filter=40.0)
    assert continuous.state_labels == ["z", "command_filtered"]
    resp = control.input_output_response(continuous, t, [x, v, cur], X0=[0.0, cur[0]],
                                         solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10, "max_step": t[1]})
    ref = table.simulate(t, x, cur, velocity=v, command_filter=40.0)
    err = np.sqrt(np.mean((np.ravel(resp.outputs) - ref) ** 2) / np.mean(ref**2))
    assert err <= 1e-3
