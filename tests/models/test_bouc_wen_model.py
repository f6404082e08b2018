"""BoucWen: gauge, invariants, limit cases, batch evaluation, bounds (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrid.exceptions import ModelError
from mrid.models import BoucWen, bouc_wen_torque_batch
from mrid.seed import TABLE1_ALPHA, TABLE1_C, TABLE1_READINGS

T = np.linspace(0.0, 2.0, 4001)
X = 0.05 * np.sin(2 * np.pi * T) + 0.01 * np.sin(2 * np.pi * 3.3 * T)


def _table1(reading="text-order", i=0, **kw):
    A, beta, gamma = TABLE1_READINGS[reading]
    p = {"alpha": TABLE1_ALPHA[i], "c": TABLE1_C[i], "A": A, "beta": beta, "gamma": gamma}
    return BoucWen(**{**p, **kw})


@pytest.mark.parametrize("n", [2.0, 1.5, 3.0])
@pytest.mark.parametrize("A_new", [1.0, 0.05, 250.0])
def test_gauge_leaves_torque_and_invariants_unchanged(n, A_new):
    m = _table1(n=n)
    g = m.to_gauge(A=A_new)
    assert g.params["A"] == A_new
    T1, T2 = m.torque(T, X), g.torque(T, X)
    assert np.max(np.abs(T1 - T2)) <= 1e-9 * np.max(np.abs(T1))
    for key, value in m.invariants().items():
        assert g.invariants()[key] == pytest.approx(value, rel=1e-12)


def test_gauge_map_for_n2_is_the_seed_notes():
    m = _table1("swapped")
    g = m.to_gauge(A=3.0)
    s = 3.0 / m.params["A"]
    assert g.params["beta"] == pytest.approx(m.params["beta"] / s, rel=1e-15)
    assert g.params["gamma"] == pytest.approx(m.params["gamma"] / s, rel=1e-15)
    assert g.params["alpha"] == pytest.approx(m.params["alpha"] / s, rel=1e-15)


def test_invariants_values():
    m = BoucWen(alpha=2.0, c=0.3, A=4.0, beta=3.0, gamma=1.0)
    inv = m.invariants()
    assert inv["yield_torque"] == pytest.approx(2.0 * np.sqrt(4.0 / 4.0))
    assert inv["pre_yield_stiffness"] == 8.0
    assert inv["shape_ratio"] == pytest.approx(1.0 / 3.0)
    m3 = m.with_params(n=3.0)
    assert m3.invariants()["yield_torque"] == pytest.approx(2.0 * (4.0 / 4.0) ** (1 / 3))


def test_yield_torque_is_the_saturated_torque():
    m = _table1(c=0.0)
    x = np.linspace(0.0, 1.0, 2001)  # far past yield
    assert m.torque(x, x, velocity=np.zeros_like(x))[-1] == pytest.approx(
        m.invariants()["yield_torque"], rel=1e-12)


@pytest.mark.parametrize("n", [2.0, 1.7])
def test_beta_gamma_zero_gives_z_equal_A_x(n):
    m = BoucWen(alpha=1.0, c=0.0, A=4.9999, beta=0.0, gamma=0.0, n=n)
    assert np.allclose(m.z(X), 4.9999 * (X - X[0]), rtol=1e-13, atol=1e-15)
    assert m.invariants()["yield_torque"] == np.inf


def test_torque_is_eq2():
    m = _table1(i=6)
    v = np.cos(T)
    assert np.array_equal(m.torque(T, X, velocity=v),
                          m.params["c"] * v + m.params["alpha"] * m.z(X))


def test_default_velocity_is_second_order_gradient():
    m = _table1()
    v = np.gradient(X, T, edge_order=2)
    assert np.allclose(m.torque(T, X), m.torque(T, X, velocity=v), rtol=0, atol=1e-12)


def test_initial_state():
    m = _table1("swapped")
    z0 = 0.5 * np.sqrt(1.0 / (26882.807 + 4.9999))
    assert m.z(X, z0=z0)[0] == z0
    assert np.array_equal(m.torque(T, X, z0=z0), m.torque(T, X, state0=[z0]))
    with pytest.raises(ModelError, match="unstable fixed point"):
        m.torque(T, X, z0=1.0)
    with pytest.raises(ModelError, match="z0 or state0"):
        m.torque(T, X, z0=0.0, state0=[0.0])


def test_batch_equals_one_model_at_a_time():
    rows = []
    for reading in TABLE1_READINGS:
        A, beta, gamma = TABLE1_READINGS[reading]
        rows += [(a, c, A, beta, gamma) for a, c in zip(TABLE1_ALPHA, TABLE1_C, strict=True)]
    P = np.array(rows)
    v = np.gradient(X, T, edge_order=2)
    out = bouc_wen_torque_batch(X, v, P)
    assert out.shape == (len(rows), len(X))
    names = ("alpha", "c", "A", "beta", "gamma")
    for k, row in enumerate(rows):
        ref = BoucWen(**dict(zip(names, row, strict=True))).torque(T, X, velocity=v)
        # stepped (numba batch) and run by run (numpy torque): one exact path, equal to
        # rounding; near the unstable fixed point (gamma << beta: the text-order reading
        # has gamma/beta = 4e-5) rounding grows by about beta/gamma, hence 1e-10
        np.testing.assert_allclose(out[k], ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    # one record per set
    Xk = np.vstack([X * (1 + 0.1 * k) for k in range(len(rows))])
    Vk = np.vstack([v * (1 + 0.1 * k) for k in range(len(rows))])
    out2 = bouc_wen_torque_batch(Xk, Vk, P, z0=np.full(len(rows), 1e-3))
    ref = BoucWen(**dict(zip(names, rows[3], strict=True))).torque(T, Xk[3], Vk[3], z0=1e-3)
    np.testing.assert_allclose(out2[3], ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_batch_rejects_bad_shapes_and_values():
    with pytest.raises(ModelError, match=r"shape \(K, 5\)"):
        bouc_wen_torque_batch(X, X, np.ones((2, 4)))
    with pytest.raises(ModelError, match=r"beta \+ gamma = -1.0 must be >= 0"):
        bouc_wen_torque_batch(X, X, [[1.0, 1.0, 1.0, -2.0, 1.0]])
    with pytest.raises(ModelError, match="displacement"):
        bouc_wen_torque_batch(np.ones((3, 10)), np.ones((3, 10)), np.ones((2, 5)))


def _logu(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: 10.0**e)


PARAMS = st.fixed_dictionaries({
    "alpha": _logu(1e-9, 1e9), "c": _logu(1e-9, 1e9), "A": _logu(1e-9, 1e9),
    "beta": st.one_of(st.just(0.0), _logu(1e-9, 1e15)),
    "gamma": st.one_of(st.just(0.0), _logu(1e-9, 1e15)),
})


@settings(max_examples=60, deadline=None)
@given(PARAMS, _logu(1e-4, 10.0), st.integers(0, 2**31))
def test_no_nan_or_overflow_within_bounds_n2(p, amplitude, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 400)
    x = np.concatenate([amplitude * np.sin(2 * np.pi * 3 * t[:200]),
                        amplitude * np.cumsum(rng.standard_normal(200)) / 10])
    m = BoucWen(**p)
    out = m.torque(t, x)
    assert np.isfinite(out).all()
    if p["beta"] + p["gamma"] > 0:
        zmax = (p["A"] / (p["beta"] + p["gamma"])) ** 0.5
        assert np.max(np.abs(m.z(x))) <= zmax * (1 + 1e-9)


@settings(max_examples=25, deadline=None)
@given(PARAMS, st.floats(1.0, 10.0), _logu(1e-4, 10.0))
def test_no_nan_or_overflow_within_bounds_general_n(p, n, amplitude):
    t = np.linspace(0.0, 1.0, 60)
    x = amplitude * np.sin(2 * np.pi * 2 * t)
    out = BoucWen(**p, n=n).torque(t, x)
    assert np.isfinite(out).all()
