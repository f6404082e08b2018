"""The plan's tests against random ones on a synthetic damper (issue 26, done-when): refitted, not predicted."""

from __future__ import annotations

import numpy as np
import pytest

import planning_reference as damper


@pytest.mark.slow
def test_the_plans_three_tests_beat_the_median_of_random_picks():
    """Fitted from 2 mm tests (one amplitude, two frequencies), the damper gets three more tests:
    the plan's top 3, or 3 drawn at random from the same 120-test grid (20 draws).  Each set is
    simulated with noise and refitted.  The plan's shrinks the mean relative standard error of the
    per-current values (alpha, c, beta, gamma) at least twice as much as the median draw's, and
    its held-out error at 1.5 x the training velocity is below the median draw's.
    ``benchmarks/bench_plan.py`` prints the same figures."""
    out = damper.compare_with_random(n_random=20)
    shrink_plan = out["se0"] - out["plan_se"]
    shrink_random = out["se0"] - np.median(out["random_se"])
    assert shrink_plan >= 2.0 * shrink_random, out
    assert out["plan_held"] < np.median(out["random_held"]), out
    assert out["plan_held"] < out["held0"]
