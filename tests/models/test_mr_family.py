"""The MR model family: references, limit cases, energy, design, interface and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _reference import dahl_z_time, shoelace, spencer_force_time

from mrid.exceptions import ModelError
from mrid.models import (
    MODELS,
    SPENCER_1997_SI,
    Bingham,
    BoucWen,
    Dahl,
    HyperbolicTangent,
    HysteresisModel,
    Spencer,
    get_model,
    spencer_1997_params,
    spencer_current_law,
    velocity_from_displacement,
)
from mrid.seed import TABLE1_ALPHA, TABLE1_C, TABLE1_READINGS

A_T, BETA_T, GAMMA_T = TABLE1_READINGS["text-order"]

#: one instance of every registered model, with non-trivial parameters
INSTANCES = {
    "bouc-wen": BoucWen(alpha=TABLE1_ALPHA[3], c=TABLE1_C[3], A=A_T, beta=BETA_T, gamma=GAMMA_T),
    "spencer": Spencer(**spencer_1997_params(1.0)),
    "bingham": Bingham(f_c=4.0, c0=0.3, f0=0.1, v_smooth=0.02),
    "dahl": Dahl(k=2.0, c=0.2, f_d=3.0, f0=-0.1, sigma=300.0),
    "tanh": HyperbolicTangent(c=0.2, k=1.5, alpha=3.0, beta=20.0, delta=0.4, f0=0.05),
}


def _cycles(amplitude, frequency, samples_per_cycle, cycles):
    t = np.arange(int(cycles * samples_per_cycle) + 1) / (frequency * samples_per_cycle)
    return t, amplitude * np.sin(2 * np.pi * frequency * t)


def test_registry_has_every_model_and_rejects_unknown_names():
    assert set(MODELS) == {"bouc-wen", "spencer", "bingham", "dahl", "tanh"}
    for name, cls in MODELS.items():
        assert get_model(name) is cls and cls.name == name
    with pytest.raises(ModelError, match="unknown model 'bouc_wen'.*bingham, bouc-wen, dahl"):
        get_model("bouc_wen")


@pytest.mark.parametrize("u", [0.0, 1.0, 2.25])
@pytest.mark.parametrize("fs", [500.0, 5000.0])
def test_spencer_matches_radau(u, fs):
    p = spencer_1997_params(u)
    t = np.arange(0.0, 0.4 + 1e-12, 1.0 / fs)[:301]
    x = 0.015 * np.sin(2 * np.pi * 2.5 * t)
    v = np.gradient(x, t, edge_order=2)
    F = Spencer(**p).torque(t, x, velocity=v)
    Fr = spencer_force_time(t, x, v, p, x[0], 0.0)
    assert np.max(np.abs(F - Fr)) < 1e-8 * np.max(np.abs(Fr))
    coarse = Spencer(**p).torque(t, x, velocity=v, tol=1e-5)
    assert 1e-12 < np.max(np.abs(coarse - Fr)) / np.max(np.abs(Fr)) < 1e-3


def test_spencer_si_table_and_current_law():
    # Spencer et al. (1997) Table 1 is in N/cm, N*s/cm and cm^-2
    assert SPENCER_1997_SI["c0a"] == pytest.approx(21.0 * 100)
    assert SPENCER_1997_SI["alpha_b"] == pytest.approx(695.0 * 100)
    assert SPENCER_1997_SI["beta"] == pytest.approx(363.0 * 1e4)
    assert SPENCER_1997_SI["x0"] == pytest.approx(14.3 / 100)
    law = spencer_current_law(2.0, 1.0, 0.5, 2.0, 0.25, 3.0, 1.5)
    assert law == {"alpha": 2.0, "c0": 2.5, "c1": 6.0}
    assert spencer_1997_params(1.0)["alpha"] == pytest.approx(14000.0 + 69500.0)


def test_spencer_state0_and_admissibility():
    t, x = _cycles(0.01, 2.0, 200, 1)
    m = Spencer(**spencer_1997_params(0.5))
    assert not np.array_equal(m.torque(t, x), m.torque(t, x, state0=(0.002, 0.0)))
    assert np.array_equal(m.torque(t, x), m.torque(t, x, state0=(x[0], 0.0)))
    with pytest.raises(ModelError, match="'c0' \\+ 'c1'"):
        Spencer(c0=0.0, c1=0.0)


def test_dahl_matches_radau():
    t, x = _cycles(0.02, 1.5, 100, 1.5)
    m = INSTANCES["dahl"]
    zr = dahl_z_time(t, x, m.params["sigma"], 0.2)
    v = velocity_from_displacement(t, x)
    p = m.params
    expected = p["k"] * x + p["c"] * v + p["f_d"] * zr + p["f0"]
    assert np.max(np.abs(m.torque(t, x, state0=[0.2]) - expected)) < 1e-9 * np.abs(expected).max()


def test_tanh_is_kwoks_formula():
    t, x = _cycles(0.02, 1.0, 200, 1)
    v = np.cos(7 * t)
    m = INSTANCES["tanh"]
    p = m.params
    expected = (p["c"] * v + p["k"] * x + p["alpha"] * np.tanh(p["beta"] * v + p["delta"] * np.sign(x))
                + p["f0"])
    assert np.array_equal(m.torque(t, x, velocity=v), expected)


def test_bingham_exact_and_smooth_sign():
    v = np.array([-2.0, -1e-3, 0.0, 1e-3, 2.0])
    t = np.arange(5.0)
    exact = Bingham(f_c=2.0, c0=0.5, f0=0.1).torque(t, np.zeros(5), velocity=v)
    assert np.array_equal(exact, 2.0 * np.sign(v) + 0.5 * v + 0.1)
    smooth = Bingham(f_c=2.0, c0=0.5, f0=0.1, v_smooth=1e-2).torque(t, np.zeros(5), velocity=v)
    assert smooth[2] == pytest.approx(0.1) and abs(smooth[3] - 0.1) < 2.0 * 0.11


def _c_eq(x, T, frequency, amplitude):
    """Seed Eq. 1 with a local shoelace EDC."""
    return shoelace(x, T) / (2 * np.pi**2 * frequency * amplitude**2)


@pytest.mark.parametrize("frequency", [0.5, 3.0])
def test_pure_viscous_bingham_has_c_eq_equal_to_c(frequency):
    t, x = _cycles(0.1, frequency, 10_000, 1)
    T = Bingham(f_c=0.0, c0=2.68, f0=0.0).torque(t, x)
    assert _c_eq(x, T, frequency, 0.1) == pytest.approx(2.68, rel=1e-6)


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_loop_shoelace_edc_equals_work_integral(name):
    """EDC of the steady loop (shoelace) equals the work of the model's own output."""
    amplitude = 0.015 if name == "spencer" else 0.05
    spc = 20_000
    t, x = _cycles(amplitude, 2.0, spc, 3)
    w = 2 * np.pi * 2.0
    v = amplitude * w * np.cos(w * t)
    T = INSTANCES[name].torque(t, x, velocity=v)
    last = slice(2 * spc, 3 * spc + 1)
    edc = shoelace(x[last], T[last])
    tv = T[last] * v[last]
    work = np.sum(0.5 * (tv[1:] + tv[:-1]) * np.diff(t[last]))
    assert edc > 0
    assert work == pytest.approx(edc, rel=2e-4)


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_design_reproduces_torque(name):
    m = INSTANCES[name]
    t, x = _cycles(0.02, 2.0, 500, 2)
    nonlinear = {k: m.params[k] for k in m.nonlinear()}
    offset, basis = type(m).design(t, x, None, **nonlinear)
    assert basis.shape == (len(t), len(m.linear)) and offset.shape == (len(t),)
    theta = np.array([m.params[k] for k in m.linear])
    T = m.torque(t, x)
    assert np.allclose(offset + basis @ theta, T, rtol=0, atol=1e-12 * np.abs(T).max())


def test_bouc_wen_design_contract():
    assert BoucWen.linear == ("c", "alpha", "f0")
    t, x = _cycles(0.02, 2.0, 100, 1)
    v = np.cos(t)
    offset, basis = BoucWen.design(t, x, v, A=A_T, beta=BETA_T, gamma=GAMMA_T)
    assert np.array_equal(offset, np.zeros(len(t)))
    assert np.array_equal(basis[:, 0], v)
    assert np.array_equal(basis[:, 1], BoucWen(A=A_T, beta=BETA_T, gamma=GAMMA_T).z(x))
    with pytest.raises(ModelError, match="'alpha' is linear"):
        BoucWen.design(t, x, v, alpha=1.0)
    with pytest.raises(ModelError, match="unknown parameter 'bet'"):
        BoucWen.design(t, x, v, bet=1.0)


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_dict_round_trip_and_with_params(name):
    m = INSTANCES[name]
    d = json.loads(json.dumps(m.to_dict()))
    assert HysteresisModel.from_dict(d) == m
    assert type(m).from_dict(d) == m
    first = m.parameters[0].name
    m2 = m.with_params(**{first: m.params[first] * 1.5 + 1.0})
    assert m2.params[first] != m.params[first] and m.params == INSTANCES[name].params


def test_parameters_declared_once_with_units_and_bounds():
    for cls in MODELS.values():
        names = cls.parameter_names()
        assert len(set(names)) == len(names)
        assert set(cls.linear) <= set(names)
        for p in cls.parameters:
            assert p.lower <= p.default <= p.upper and p.unit and p.description
            assert p.scale > 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"alpha": 1.0, "bta": 2.0}, "unknown parameter 'bta'"),
    ({"beta": -2e3}, r"beta \+ gamma = -1000.0 must be >= 0"),
    ({"gamma": -1.0}, "parameter 'gamma' = -1.0 is outside its bounds"),
    ({"gamma": float("nan")}, "parameter 'gamma' must be finite"),
    ({"A": 0.0}, "parameter 'A' = 0.0 is outside"),
    ({"n": 0.5}, "parameter 'n'"),
    ({"c": "fast"}, "parameter 'c' must be a number"),
])
def test_bad_parameters_raise_model_error_naming_them(kwargs, match):
    with pytest.raises(ModelError, match=match):
        BoucWen(**kwargs)


def test_bad_inputs_raise_model_error():
    m = INSTANCES["bouc-wen"]
    with pytest.raises(ModelError, match="strictly increasing"):
        m.torque([0.0, 1.0, 1.0], [0.0, 0.1, 0.2])
    with pytest.raises(ModelError, match="time has 2 samples"):
        m.torque([0.0, 1.0], [0.0, 0.1, 0.2])
    with pytest.raises(ModelError, match="velocity is not finite"):
        m.torque([0.0, 1.0], [0.0, 0.1], velocity=[0.0, np.inf])
    with pytest.raises(ModelError, match="state0"):
        INSTANCES["spencer"].torque([0.0, 1.0], [0.0, 0.1], state0=[0.0])
    with pytest.raises(ModelError, match="'model' and 'params'"):
        HysteresisModel.from_dict({"params": {}})
    with pytest.raises(ModelError, match="not 'dahl'"):
        Dahl.from_dict(INSTANCES["tanh"].to_dict())


def test_velocity_from_displacement_is_numpy_gradient_on_a_nonuniform_grid():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 500))
    x = np.sin(7 * t) + 0.1 * t**2
    assert np.allclose(velocity_from_displacement(t, x), np.gradient(x, t, edge_order=2),
                       rtol=1e-12, atol=1e-12)
    assert np.array_equal(velocity_from_displacement([0.0, 2.0], [1.0, 2.0]), [0.5, 0.5])
    with pytest.raises(ModelError, match="at least 2 samples"):
        velocity_from_displacement([0.0], [1.0])


def _bounded(spec, lo=-1e6, hi=1e6):
    from hypothesis import strategies as st

    return st.floats(max(spec.lower, lo), min(spec.upper, hi), allow_nan=False)


def _family_params(cls):
    from hypothesis import strategies as st

    return st.fixed_dictionaries({p.name: _bounded(p) for p in cls.parameters})


@pytest.mark.parametrize("cls", [Bingham, Dahl, HyperbolicTangent])
def test_memoryless_and_dahl_models_finite_within_bounds(cls):
    from hypothesis import given, settings

    t = np.linspace(0.0, 1.0, 300)
    x = 0.3 * np.sin(2 * np.pi * 2 * t) + 0.01 * np.cos(40 * t)

    @settings(max_examples=40, deadline=None)
    @given(_family_params(cls))
    def check(p):
        out = cls(**p).torque(t, x)
        assert np.isfinite(out).all()
        if cls is Dahl:
            z = (out - p["k"] * x - p["c"] * velocity_from_displacement(t, x) - p["f0"])
            assert np.all(np.abs(z) <= p["f_d"] * (1 + 1e-9) + 1e-6 * (np.abs(out).max() + 1))

    check()


def test_to_dict_carries_units():
    d = INSTANCES["bouc-wen"].to_dict()
    assert d["units"]["c"] == "N*m*s/rad" and d["units"]["A"] == "1"


def test_spencer_finite_over_wide_parameter_ranges():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    def logu(lo, hi):
        return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: 10.0**e)

    t = np.arange(300) * 1e-3
    params = st.fixed_dictionaries({
        "alpha": logu(1.0, 1e7), "c0": logu(1.0, 1e7), "c1": logu(1.0, 1e7),
        "k0": logu(1e-3, 1e7), "k1": logu(1e-3, 1e5), "A": logu(1e-2, 1e4),
        "beta": logu(1e-2, 1e10), "gamma": logu(1e-2, 1e10), "n": st.floats(1.0, 4.0),
    })

    @settings(max_examples=15, deadline=None)
    @given(params, logu(1e-4, 0.1), st.floats(0.1, 20.0))
    def check(p, amplitude, frequency):
        x = amplitude * np.sin(2 * np.pi * frequency * t)
        assert np.isfinite(Spencer(**p, x0=0.0).torque(t, x)).all()

    check()
