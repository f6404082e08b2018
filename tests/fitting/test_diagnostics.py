"""Diagnostics that speak (issue 11, item 3): each warning fires on a case made for it,
and the bundled seed fit stays clean."""

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops, seed_truth_dict

from mrid.datasets import seed_gearbox_path
from mrid.fitting import fit_global
from mrid.fitting.diagnostics import effective_sample_size
from mrid.loops import LoopRecord, RecordSet, read_loops
from mrid.models import Bingham, BoucWen, Dahl, HyperbolicTangent, Spencer


def _shifted(recs, extra):
    """Records with ``extra(record)`` added to the load [N*m]."""
    return RecordSet([LoopRecord(r.time, r.displacement, r.load + extra(r), r.current, test=r.test,
                                 frequency=r.frequency) for r in recs])


@pytest.fixture(scope="module")
def seed_like():
    t = seed_truth_dict()
    recs, _ = make_loops(t["currents"][::3], t["alpha"][::3], t["c"][::3], A=t["A"], beta=t["beta"],
                         gamma=t["gamma"], noise=0.005, seed=4)
    return recs


def test_bundled_seed_fit_is_clean():
    res = fit_global(read_loops(seed_gearbox_path()))
    assert res.warnings == ()


def test_effective_sample_size_of_white_and_correlated_noise():
    rng = np.random.default_rng(0)
    e = rng.normal(size=20000)
    assert effective_sample_size(e) == pytest.approx(20000, rel=0.1)
    ar = np.zeros_like(e)
    for k in range(1, e.size):
        ar[k] = 0.9 * ar[k - 1] + e[k]
    assert effective_sample_size(ar) == pytest.approx(20000 * 0.1 / 1.9, rel=0.3)  # AR(1): n(1-rho)/(1+rho)


def _friction_damper(stiffness=0.0, c0=0.4):
    """Coulomb friction + viscous + an optional spring, sinusoids at two currents, 0.5 % noise [N*m]."""
    rng = np.random.default_rng(8)
    t = np.arange(0.0, 4.0, 1e-3)
    x, v = 0.17 * np.sin(2 * np.pi * t), 0.17 * 2 * np.pi * np.cos(2 * np.pi * t)
    recs = []
    for k, (i, f_c) in enumerate(((0.0, 1.0), (1.0, 3.0))):
        load = f_c * np.tanh(v / 0.02) + c0 * v + stiffness * x
        load = load + rng.normal(0.0, 0.005 * np.abs(load).max(), t.size)
        recs.append(LoopRecord(t, x, load, i, test=f"T{k}", velocity=v, frequency=1.0))
    return RecordSet(recs)


def test_missing_stiffness_is_named():
    res = fit_global(_friction_damper(stiffness=8.0), "bingham", fixed={"v_smooth": 0.02})
    assert any("residual correlated with displacement" in w and "the model misses a stiffness" in w
               for w in res.warnings), res.warnings


def test_missing_velocity_term_is_named():
    res = fit_global(_friction_damper(), "bingham", fixed={"v_smooth": 0.02, "c0": 0.0})
    assert any("residual correlated with velocity" in w and "the model misses a velocity term" in w
               for w in res.warnings), res.warnings


def test_friction_damper_fit_is_clean():
    res = fit_global(_friction_damper(), "bingham", fixed={"v_smooth": 0.02})
    assert res.warnings == ()


def test_linear_parameter_at_its_bound(seed_like):
    # a negative viscous part (a phase lag of the load cell) drives c onto its bound 0 at every current
    lagging = _shifted(seed_like, lambda r: -0.3 * np.gradient(r.displacement, r.time))
    res = fit_global(lagging)
    assert any(w.startswith("c@") and "is at a bound of its range" in w for w in res.warnings), res.warnings


def test_degenerate_shape_is_named():
    recs, _ = make_loops([0.0, 1.0], [500.0, 800.0], [0.1, 0.3], beta=-0.95 * 3e4, gamma=3e4, noise=0.002)
    res = fit_global(recs)
    assert any(w.startswith("degenerate hysteresis shape") and "times the elastic slope" in w
               and "--constrain gamma=beta" in w for w in res.warnings), res.warnings


def test_yield_displacement_beyond_the_amplitude_is_named():
    recs, _ = make_loops([0.0, 1.0], [500.0, 800.0], [0.1, 0.3], beta=5.0, gamma=5.0, noise=0.002)
    res = fit_global(recs)  # yield displacement sqrt(1/10) = 0.32 rad against 0.17 rad of amplitude
    assert any("yield displacement (A/(beta + gamma))^(1/n)" in w and "above the data's amplitude" in w
               for w in res.warnings), res.warnings


def test_bingham_smoothing_velocity_beyond_the_data_is_named(seed_like):
    res = fit_global(seed_like, "bingham", fixed={"v_smooth": 50.0})  # top velocity is 1.1 rad/s
    assert any(w.startswith("v_smooth = 50 is above the data's top velocity") for w in res.warnings)


def test_model_hooks_on_their_own():
    scales = {"amplitude": np.array([0.1]), "top_velocity": np.array([1.0]), "step": np.array([1e-3])}
    cur = np.array([0.5])

    def bw(**kw):
        return {k: np.array([v]) for k, v in {"A": 1.0, "n": 2.0, **kw}.items()}

    assert BoucWen.fit_diagnostics(bw(beta=1e4, gamma=1e4), cur, scales) == []
    (w,) = BoucWen.fit_diagnostics(bw(beta=1e12, gamma=1e12), cur, scales)
    assert "below the displacement step between samples" in w
    (w,) = Spencer.fit_diagnostics(bw(beta=-0.9e4, gamma=1e4), cur, scales)
    assert "20 times the elastic slope" in w
    assert Bingham.fit_diagnostics({"v_smooth": np.array([0.5])}, cur, scales) == []
    (w,) = HyperbolicTangent.fit_diagnostics({"beta": np.array([0.1])}, cur, scales)
    assert "1/beta = 10 is above the data's top velocity" in w
    (w,) = Dahl.fit_diagnostics({"sigma": np.array([1.0])}, cur, scales)
    assert "1/sigma = 1 is above the data's amplitude" in w
