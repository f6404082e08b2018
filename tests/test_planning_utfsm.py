"""``mrid plan`` on the real UTFSM damper, Spencer (issue 26, done-when; docs/planning.md)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mrid
from mrid.planning import make_plan


@pytest.fixture(scope="module")
def spencer():
    records = mrid.load_utfsm()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mrid.EnvelopeWarning)
        fit = mrid.fit_global(records, "spencer", samples_per_cycle=100, n_starts=1)  # the default form, as CV runs it
    return fit, fit.table(), records


@pytest.mark.slow
def test_the_shape_plan_goes_to_the_currents_whose_shape_is_unidentified(spencer):
    fit, table, records = spencer
    rel = np.abs(fit.stderr["beta"] / fit.values["beta"])
    unidentified = {float(i) for i, r in zip(fit.currents, rel, strict=True) if r > 1.0}
    assert unidentified == {0.0, 0.25}  # beta and gamma there: standard errors above the values
    plan = make_plan(table, records, objective="beta,gamma", budget=2)
    assert {r["current"] for r in plan.rows} == unidentified
    assert any("degenerate hysteresis shape" in n for n in plan.notes)  # the prediction says where it fails


@pytest.mark.slow
def test_a_target_velocity_names_tests_at_the_unseen_126_mm_s(spencer):
    _, table, records = spencer
    plan = make_plan(table, records, target="velocity=0.13", budget=3)
    assert all(r["peak_velocity"] >= 0.126 for r in plan.rows)
    assert all(r["coverage_gain"] > 0 for r in plan.rows)
    assert len({r["current"] for r in plan.rows}) == 3  # one per current: each reaches it at its own
