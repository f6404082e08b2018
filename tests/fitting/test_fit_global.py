import json

import numpy as np
import pytest
from synthetic_bouc_wen import invariants, make_loops, truth_nrmse

from mrid.exceptions import FitError, InputError, LoopFormatError, ModelError, SegmentationError
from mrid.fitting import fit_global, fit_records, predict
from mrid.loops import LoopRecord, RecordSet


def _check_recovery(res, truth, tol=0.02):
    ty, k, shape = invariants(truth["alpha"], truth["A"], truth["beta"], truth["gamma"])
    inv = res.invariants()
    yield_load = "yield_force" if res.kind == "linear" else "yield_torque"  # named by the device's kind
    assert set(inv) == {yield_load, "pre_yield_stiffness", "shape_ratio"}
    np.testing.assert_allclose(inv[yield_load]["value"], ty, rtol=tol)
    np.testing.assert_allclose(inv["pre_yield_stiffness"]["value"], k, rtol=tol)
    np.testing.assert_allclose(inv["shape_ratio"]["value"], shape, rtol=tol)
    np.testing.assert_allclose(res.values["c"], truth["c"], rtol=5 * tol)


def test_seed_device_recovered_at_the_noise_floor(seed_truth):
    """7 currents x 4 cycles, 1 kHz, 1 % noise: the seed's own identification problem."""
    recs, clean = make_loops(seed_truth["currents"], seed_truth["alpha"], seed_truth["c"], A=seed_truth["A"],
                             beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=11)
    res = fit_global(recs)
    assert res.success
    assert res.nrmse <= 1.05 * truth_nrmse(recs, clean)
    _check_recovery(res, seed_truth)
    assert res.fixed == {"A": 1.0, "n": 2.0}  # BoucWen.gauge


def test_strongly_hysteretic_linear_damper_in_newtons():
    """A linear device (m, N) whose shape ratio is far from the seed's."""
    truth = dict(alpha=np.array([2.0e5, 4.0e5, 7.0e5]), c=np.array([800.0, 1500.0, 2600.0]), A=1.0,
                 beta=3.0e4, gamma=4.5e4)
    recs, clean = make_loops([0.0, 0.5, 1.0], truth["alpha"], truth["c"], beta=truth["beta"],
                             gamma=truth["gamma"], amplitude=0.01, frequency=2.0, cycles=5, fs=2000.0,
                             noise=0.01, seed=3, kind="linear")
    res = fit_global(recs)
    assert res.units["alpha"].startswith("N")
    assert res.nrmse <= 1.05 * truth_nrmse(recs, clean)
    _check_recovery(res, truth)


def test_record_starting_mid_cycle_and_measured_velocity(seed_truth):
    recs, clean = make_loops(seed_truth["currents"][::3], seed_truth["alpha"][::3], seed_truth["c"][::3],
                             A=seed_truth["A"], beta=seed_truth["beta"], gamma=seed_truth["gamma"],
                             phase=2.0, seed=5, with_velocity=True)
    # z starts at 0 in the fit, but the data started from rest earlier: the burn-in absorbs it
    res = fit_global(recs)
    assert res.nrmse <= 1.1 * truth_nrmse(recs, clean)


def test_quantised_encoder_does_not_wreck_the_fit(seed_truth):
    quantum = 2 * np.pi / 4096  # a 12-bit encoder [rad]
    recs, clean = make_loops(seed_truth["currents"], seed_truth["alpha"], seed_truth["c"], A=seed_truth["A"],
                             beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=7, quantum=quantum)
    res = fit_global(recs)
    assert res.nrmse <= 1.3 * truth_nrmse(recs, clean)
    ty, k, _ = invariants(seed_truth["alpha"], seed_truth["A"], seed_truth["beta"], seed_truth["gamma"])
    np.testing.assert_allclose(res.invariants()["yield_torque"]["value"], ty, rtol=0.03)


def test_report_and_summary(seed_truth):
    recs, _ = make_loops(seed_truth["currents"][:3], seed_truth["alpha"][:3], seed_truth["c"][:3],
                         A=seed_truth["A"], beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=2)
    res = fit_global(recs)
    text = res.fit_report()
    for section in ("[[Model]]", "[[Fit Statistics]]", "[[Shared parameters]]", "[[Per-current parameters]]",
                    "[[Records]]", "[[Gauge invariants]]"):
        assert section in text
    summary = json.loads(json.dumps(res.summary(), allow_nan=False))
    assert summary["model"] == "bouc-wen"
    assert len(summary["records"]) == 3
    assert set(summary["parameters"]) >= {"alpha", "c", "A", "beta", "gamma"}
    assert all(np.isfinite(summary["parameters"]["beta"]["stderr"]))


def test_shared_alpha_is_an_option(seed_truth):
    recs, _ = make_loops(seed_truth["currents"][:2], [120.0, 120.0], [0.1, 0.3], A=1.0,
                         beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=4)
    res = fit_global(recs, shared=["A", "beta", "gamma", "n", "alpha"])
    assert res.values["alpha"][0] == res.values["alpha"][1]
    np.testing.assert_allclose(res.values["alpha"], 120.0, rtol=0.02)


def test_per_record_fits(seed_truth):
    recs, _ = make_loops(seed_truth["currents"][:2], seed_truth["alpha"][:2], seed_truth["c"][:2],
                         A=seed_truth["A"], beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=9)
    fits = fit_records(recs)
    assert [f.currents.tolist() for f in fits] == [[r.current] for r in recs]
    for f, r in zip(fits, recs, strict=True):
        alone = fit_global(RecordSet([r], recs.metadata))
        assert [rf.test for rf in f.records] == [r.test]
        for name, v in alone.values.items():
            np.testing.assert_array_equal(f.values[name], v)


def test_table_predicts_held_out_currents_within_one_percent():
    """Smooth current laws: fit at 5 currents, predict loops measured at 4 others."""
    def alpha(i):
        return 100.0 + 60.0 * i - 15.0 * i**2

    def c(i):
        return 0.10 + 0.2 * i**2

    fit_i = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    held_i = np.array([0.125, 0.375, 0.6, 0.9])
    kw = dict(A=1.0, beta=2.0e4, gamma=2.0e3, noise=0.005)
    train, _ = make_loops(fit_i, alpha(fit_i), c(fit_i), seed=21, **kw)
    held, clean = make_loops(held_i, alpha(held_i), c(held_i), seed=22, **kw)
    table = fit_global(train).table()
    pred = predict(table, held)
    floor = truth_nrmse(held, clean)
    for r in pred.records:
        assert r.nrmse < 0.01
        assert r.nrmse < floor * 1.2 + 0.002


def test_unknown_model_and_parameter_names(seed_truth):
    recs, _ = make_loops([0.0], [100.0], [0.1], beta=1e4, gamma=10.0, seed=1)
    with pytest.raises(ModelError, match="unknown model 'bogus'"):
        fit_global(recs, model="bogus")
    with pytest.raises(InputError, match="'delta' is not a parameter"):
        fit_global(recs, shared=["delta"])


def test_record_without_a_full_cycle():
    t = np.linspace(0, 0.2, 200)
    rec = LoopRecord(t, 0.1 * np.sin(2 * np.pi * t), np.sin(2 * np.pi * t), 0.0)
    with pytest.raises(SegmentationError, match="no full cycle"):
        fit_global(RecordSet([rec]))


def test_non_convergence_is_an_error_not_a_table(seed_truth):
    recs, _ = make_loops(seed_truth["currents"][:2], seed_truth["alpha"][:2], seed_truth["c"][:2],
                         A=seed_truth["A"], beta=seed_truth["beta"], gamma=seed_truth["gamma"], seed=9)
    with pytest.raises(FitError, match="did not converge: Fit aborted: number of function evaluations > 2"):
        fit_global(recs, solver={"max_nfev": 2}, n_starts=1)


def test_zero_load_is_refused_as_bad_input():
    # a dead load cell: nothing to identify; refused where the record is made (docs/limits.md)
    t = np.arange(0.0, 4.0, 1e-3)
    with pytest.raises(LoopFormatError, match="torque is zero everywhere"):
        LoopRecord(t, 0.1 * np.sin(2 * np.pi * t), np.zeros_like(t), 0.0)


def test_a_search_coordinate_at_its_bound_is_named_in_the_users_parameters():
    """gamma = 0: the shape ratio gamma/(beta+gamma) sits at 0; the report says so in those names."""
    recs, _ = make_loops([0.0, 1.0], [100.0, 250.0], [0.1, 0.2], beta=4000.0, gamma=0.0, seed=8)
    res = fit_global(recs)
    assert res.at_bounds == ("gamma/(beta + gamma)",)
    assert "gamma/(beta + gamma) is at a bound of its search range" in res.warnings
    assert "log_bsum" not in res.report() and "gamma_ratio" not in res.report()
