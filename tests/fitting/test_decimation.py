"""Automatic decimation (issue 12): the searches run on a decimated sketch at the samples per
cycle the model declares, then one search polishes on every sample; the result must be
that of the fit on every sample."""

import math

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops, make_spencer_loops

import mrid.fitting.fit as fit_module
from mrid.fitting import fit_global
from mrid.models import get_model


def _cost(res) -> float:
    return sum(r.nrmse ** 2 for r in res.records)


def _assert_same_fit(sketched, full, cost_rtol, value_rtol, stderr_fraction):
    """Same cost; every value within value_rtol or within a fraction of its standard error."""
    assert math.isclose(_cost(sketched), _cost(full), rel_tol=cost_rtol)
    assert sketched.values.keys() == full.values.keys()
    for name, v in full.values.items():
        se = np.nan_to_num(full.stderr[name])
        allowed = np.maximum(value_rtol * np.abs(v), stderr_fraction * se)
        assert np.all(np.abs(sketched.values[name] - v) <= allowed), name


def test_bouc_wen_fit_on_a_sketch_lands_on_the_full_data_optimum(monkeypatch):
    # 5000 samples per cycle: the sketch keeps every 25th (200 per cycle, 600 per record)
    recs, _ = make_loops([0.0, 0.5, 1.0], [40.0, 120.0, 260.0], [2.0, 4.0, 7.0], beta=300.0, gamma=400.0,
                         fs=5000.0, cycles=3.0, noise=0.02, seed=3)
    sketched = fit_global(recs, "bouc-wen", n_starts=2)
    n_full = sketched.attempts[-1]["samples"]
    assert sketched.attempts[-1]["start"] == "best of the above"
    assert all(a["samples"] * 20 < n_full for a in sketched.attempts[:-1])
    monkeypatch.setattr(fit_module, "SKETCH_SAMPLES", 10 ** 9)  # no decimation, no polish
    full = fit_global(recs, "bouc-wen", n_starts=2)
    assert all(a["samples"] == n_full for a in full.attempts)
    _assert_same_fit(sketched, full, cost_rtol=1e-10, value_rtol=1e-6, stderr_fraction=0.0)


@pytest.fixture(scope="module")
def spencer_loops():
    return make_spencer_loops()


def test_spencer_sketch_and_search_tolerance_do_not_move_the_optimum(spencer_loops, monkeypatch):
    """Sketch at 200 samples/cycle and tolerance 1e-6, polish on every sample: against a fit
    whose every search runs on every sample at the reference tolerance 1e-9."""
    cls = get_model("spencer")
    sketched = fit_global(spencer_loops, "spencer", n_starts=1)
    n_full = sketched.attempts[-1]["samples"]
    assert sketched.attempts[0]["samples"] * 5 < n_full
    monkeypatch.setattr(cls, "sketch_samples_per_cycle", 10 ** 9)
    monkeypatch.setattr(cls, "search_options", {})
    reference = fit_global(spencer_loops, "spencer", n_starts=1)
    # every search on every sample (the Gauss-Newton polish follows there too, issue 25)
    assert {a["samples"] for a in reference.attempts} == {n_full}
    # the polish integrates at 1e-6: its optimum differs from the 1e-9 one by ~tolerance
    # (measured: cost 6e-13 relative, values 3e-6 relative except k0 and x0, which are near 0)
    _assert_same_fit(sketched, reference, cost_rtol=1e-8, value_rtol=1e-4, stderr_fraction=0.01)


def test_a_later_start_stops_when_it_reaches_the_best_cost():
    recs, _ = make_loops([0.0, 1.0], [40.0, 200.0], [2.0, 6.0], beta=300.0, gamma=400.0, noise=0.02, seed=5)
    res = fit_global(recs, "bouc-wen", n_starts=3, fixed={"A": None})
    later = [a for a in res.attempts[1:] if a["start"] != "best of the above"]
    assert later, "a second start ran"
    stopped = [a for a in later if a["message"].startswith("stopped: at the best start's optimum")]
    # searches on a sketch that a polish follows confirm the basin (BASIN_RTOL), on every sample the optimum
    sketched = res.attempts[0]["samples"] < res.attempts[-1]["samples"]
    rtol = fit_module.BASIN_RTOL if sketched else fit_module.CONFIRM_RTOL
    assert f"(cost within {rtol:g})" in stopped[0]["message"]
    assert stopped and all(a["cost"] <= res.attempts[0]["cost"] * (1 + rtol) for a in stopped)


def test_a_long_periodic_test_is_sketched_on_a_few_cycles_and_polished_on_all(monkeypatch):
    # 20 cycles per record at 400 samples per cycle: the sketch keeps the burn-in and
    # SKETCH_CYCLES cycles (at 50 samples per cycle), the polish every cycle
    recs, _ = make_loops([0.0, 0.5, 1.0], [40.0, 120.0, 260.0], [2.0, 4.0, 7.0], beta=300.0, gamma=400.0,
                         fs=400.0, cycles=20.0, noise=0.02, seed=4)
    sketched = fit_global(recs, "bouc-wen", n_starts=2)
    # 4.75 of 20 cycles, then every 3rd sample (600 per record at least): under a tenth
    assert sketched.attempts[0]["samples"] < 0.1 * 3 * 20 * 400
    monkeypatch.setattr(fit_module, "SKETCH_CYCLES", None)
    monkeypatch.setattr(fit_module, "SKETCH_SAMPLES", 10 ** 9)  # no sketch at all
    full = fit_global(recs, "bouc-wen", n_starts=2)
    assert sketched.attempts[0]["samples"] * 5 < full.attempts[0]["samples"]
    _assert_same_fit(sketched, full, cost_rtol=1e-10, value_rtol=1e-6, stderr_fraction=0.0)
