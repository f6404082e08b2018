"""mrid.planning and ``mrid plan``: which test to run next, from the fit's own sensitivities."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import mrid
import planning_reference as damper
from mrid.cli import main
from mrid.exceptions import ExtrapolationError, InputError
from mrid.loops import LoopRecord
from mrid.planning import (
    Candidate,
    make_plan,
    parse_candidates,
    parse_range,
    plan_tests,
    planned_inputs,
)

#: a small grid on the seed gearbox [rad, Hz, A]
SMALL_GRID = {"amplitude": [0.05, 0.15], "frequency": [0.5, 2.0], "current": [0.0, 1.0]}


@pytest.fixture(scope="module")
def seed():
    records = mrid.load_seed_gearbox()
    return mrid.fit_global(records).table(), records


@pytest.fixture(scope="module")
def poor_damper():
    """The synthetic damper fitted from its poor training set (2 mm at 1 and 2 Hz)."""
    records = damper.records()
    fit = mrid.fit_global(records, **damper.FIT)
    return fit, fit.table(), records


# ---- the prediction against an independent computation ----------------------------------------

def test_ranking_matches_a_brute_force_information_gain(seed):
    table, records = seed
    candidates = [Candidate(a, f, i) for i in SMALL_GRID["current"] for a in SMALL_GRID["amplitude"]
                  for f in SMALL_GRID["frequency"]]
    plan = make_plan(table, records, candidates=candidates, budget=3)
    expected = damper.brute_force_plan(table, records, candidates, 3)
    got = [(r["amplitude"], r["frequency"], r["current"]) for r in plan.rows]
    assert got == [(candidates[k].amplitude, candidates[k].frequency, candidates[k].current) for k, _ in expected]
    assert [r["information_gain"] for r in plan.rows] == pytest.approx([g for _, g in expected], rel=1e-4)
    assert plan.rows[-1]["cumulative_gain"] == pytest.approx(sum(g for _, g in expected), rel=1e-4)


def test_todays_standard_errors_are_the_fits(seed):
    """The prediction starts where the fit is: its standard errors, from the same Jacobian."""
    table, records = seed
    plan = make_plan(table, records, candidates=SMALL_GRID, budget=1)
    for b in plan.baseline:
        # the weak prior moves a value whose error exceeds it (f0) by < 1 %
        assert b["stderr"] == pytest.approx(b["table_stderr"], rel=1e-2 if b["relative_se"] > 0.5 else 1e-3), b
    assert plan.rows[0]["se_ratio"] < 1.0


def test_a_published_table_is_planned_with_its_gauge_as_tabulated(seed):
    """The seed's Table 1 has no fit options and A = 5: the plan holds A at 5 (not the model's gauge 1)."""
    _, records = seed
    table = mrid.seed_table()
    assert table.values["A"][0] != 1.0
    plan = make_plan(table, records, candidates=SMALL_GRID, budget=1)
    labels = [b["label"] for b in plan.baseline]
    assert "A" not in labels and "n" not in labels and "beta" in labels
    # the records came from Table 1 (with 1 % noise): its errors are the size of the fitted table's
    fitted = make_plan(seed[0], records, candidates=SMALL_GRID, budget=1)
    by_label = {b["label"]: b["relative_se"] for b in fitted.baseline}
    for b in plan.baseline:
        if b["label"].startswith(("alpha", "c@")):
            assert b["relative_se"] == pytest.approx(by_label[b["label"]], rel=0.05), b["label"]


def test_a_test_between_the_currents_counts_through_the_shared_values_only(seed):
    """At 0.3 A its own alpha and c are fitted with it (marginalised): it informs beta, gamma, f0 only."""
    from mrid.planning import _candidate_information, _information

    table, records = seed
    info = _information(table, records)
    (added,) = _candidate_information(info, [Candidate(0.15, 1.0, 0.3)], extrapolate=False)
    shared = [k for k, (_, g) in enumerate(info.slots) if g is None]
    others = [k for k in range(info.p) if k not in shared]
    assert np.all(added.matrix[np.ix_(others, others)] == 0) and np.all(added.matrix[np.ix_(shared, others)] == 0)
    assert np.all(np.linalg.eigvalsh(added.matrix[np.ix_(shared, shared)]) > -1e-9)
    assert np.trace(added.matrix) > 0
    # and the same sine at a tabulated current informs that current's values too
    (at_row,) = _candidate_information(info, [Candidate(0.15, 1.0, 0.4)], extrapolate=False)
    assert np.any(at_row.matrix[np.ix_(others, others)] != 0)


# ---- objectives ---------------------------------------------------------------------------------

def test_the_plan_goes_after_the_shape_the_training_set_left_loose(poor_damper):
    """2 mm tests never yield: the plan asks for large strokes at the currents whose shape is worst fixed."""
    fit, table, records = poor_damper
    plan = make_plan(table, records, candidates=damper.GRID, budget=3)
    assert all(r["amplitude"] >= 0.008 for r in plan.rows)
    worst = sorted(range(5), key=lambda g: -fit.stderr["beta"][g] / fit.values["beta"][g])[:3]
    assert sorted(r["current"] for r in plan.rows) == sorted(damper.CURRENTS[g] for g in worst)
    assert any(k.startswith("beta@") for k in plan.rows[0]["effects"])


def test_a_optimal_on_named_parameters(poor_damper):
    _, table, records = poor_damper
    plan = make_plan(table, records, candidates=damper.GRID, budget=2, objective="c")
    assert plan.objective.startswith("names: c")
    assert all(k.startswith("c@") for k in plan.rows[0]["effects"])
    # the criterion is the sum of the named relative variances: it falls test by test
    sums = [sum(v**2 for k, v in r["relative_se"].items() if k.startswith("c@")) for r in plan.rows]
    before = sum((b["stderr"] / b["value"]) ** 2 for b in plan.baseline if b["label"].startswith("c@"))
    assert before > sums[0] > sums[1]


def test_a_target_range_is_reached_first(poor_damper):
    _, table, records = poor_damper
    plan = make_plan(table, records, candidates=damper.GRID, target="velocity=0.06", budget=3)  # fitted: 25 mm/s
    assert plan.objective.startswith("envelope")
    assert all(r["peak_velocity"] >= 0.06 for r in plan.rows)
    assert all(r["coverage_gain"] > 0 for r in plan.rows)
    shortfalls = [r["range_shortfall"] for r in plan.rows]
    assert shortfalls == sorted(shortfalls, reverse=True)
    assert shortfalls[-1] == pytest.approx(2 / 5 * (1 - table.envelope["envelope_velocity_peak"][0] / 0.06), rel=0.2)


def test_the_notes_say_where_the_prediction_fails(poor_damper, seed):
    _, table, records = poor_damper
    text = " ".join(make_plan(table, records, candidates=damper.GRID, budget=1).notes)
    assert "linearised prediction" in text and "the fitted data's RMSE as its noise" in text
    # 2 mm tests never reach the yield displacement: the fit said so, the plan repeats it
    assert "the linearisation will be wrong here: yield displacement" in text
    table, records = seed
    text = " ".join(make_plan(table, records, candidates=SMALL_GRID, budget=1).notes)
    assert "at or above 100 % today (f0)" in text  # the seed's f0 is 8e-5 +/- 1.1e-4 N*m


# ---- units ------------------------------------------------------------------------------------------

def test_text_in_rig_units_json_and_csv_in_si(poor_damper, tmp_path):
    _, table, records = poor_damper
    params, loops = tmp_path / "damper.json", tmp_path / "damper.h5"
    table.write(params)
    mrid.write_loops(records, loops)
    runner = CliRunner()
    grid = "amplitude=0.012;frequency=0.5;current=0,0.5"
    text = runner.invoke(main, ["plan", str(params), str(loops), "--candidates", grid, "--budget", "2"])
    assert text.exit_code == 0, text.output
    assert "amplitude[mm]" in text.output and "peak vel.[mm/s]" in text.output
    first = next(line for line in text.output.splitlines() if line.strip().startswith("1 "))
    assert first.split()[1:4] == ["12", "0.5", "0"] or first.split()[1:4] == ["12", "0.5", "0.5"]
    out = tmp_path / "plan.csv"
    js = runner.invoke(main, ["plan", str(params), str(loops), "--candidates", grid, "--budget", "2", "--json",
                              "-o", str(out)])
    assert js.exit_code == 0, js.output
    doc = json.loads(js.output)
    assert doc["units"]["amplitude"] == "m" and doc["units"]["frequency"] == "Hz"
    assert [r["amplitude"] for r in doc["rows"]] == [0.012, 0.012]
    assert doc["rows"][0]["peak_velocity"] == pytest.approx(2 * math.pi * 0.012 * 0.5)
    import pandas as pd

    frame = pd.read_csv(out)
    assert {"amplitude[m]", "frequency[Hz]", "current[A]", "peak_velocity[m/s]", "information_gain[nats]"} \
        <= set(frame.columns)
    assert frame["amplitude[m]"].tolist() == [0.012, 0.012]


def test_rotary_text_in_degrees(seed):
    table, records = seed
    text = make_plan(table, records, candidates={**SMALL_GRID, "amplitude": [0.15]}, budget=1).report()
    assert "amplitude[deg]" in text and f"{math.degrees(0.15):.4g}" in text


def test_plan_tests_is_a_dataframe_in_si(seed):
    table, records = seed
    frame = plan_tests(table, records, candidates=SMALL_GRID, budget=2)
    assert list(frame["rank"]) == [1, 2]
    assert set(frame["amplitude"]) <= set(SMALL_GRID["amplitude"])
    assert frame.attrs["units"]["amplitude"] == "rad"
    assert any("linearised" in n for n in frame.attrs["notes"])


# ---- refusals ---------------------------------------------------------------------------------------

def test_a_candidate_outside_the_tables_currents_is_refused_unless_asked(seed, tmp_path):
    table, records = seed
    outside = [Candidate(0.15, 1.0, 1.05)]
    with pytest.raises(ExtrapolationError, match=r"1.05 A outside the table's currents \[0, 1\] A"):
        make_plan(table, records, candidates=outside)
    plan = make_plan(table, records, candidates=outside, extrapolate=True, budget=1)
    assert plan.rows[0]["current"] == 1.05
    params = tmp_path / "seed.json"
    table.write(params)
    result = CliRunner().invoke(main, ["plan", str(params), "src/mrid/data/seed_gearbox.h5",
                                       "--candidates", "current=1.05"])
    assert result.exit_code == 2
    assert result.output.startswith("mrid: error: ") and "--extrapolate" in result.output


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"budget": 0}, "budget must be a whole number >= 1"),
    ({"objective": "zeta"}, "objective 'zeta' is not 'params', 'envelope' or free parameters"),
    ({"objective": "envelope"}, "objective 'envelope' needs a target range"),
    ({"target": "speed=3"}, "range: 'speed' is not one of velocity"),
    ({"target": "velocity=-1"}, "range: velocity must be a finite range"),
    ({"target": "current=2:3"}, "range: current 2:3 A holds none of the table's currents"),
    ({"candidates": [(0.1, 1.0, 0.0)]}, "give Candidate objects or a grid mapping"),
])
def test_bad_arguments_name_themselves(seed, kwargs, match):
    table, records = seed
    with pytest.raises(InputError, match=match):
        make_plan(table, records, **{"candidates": SMALL_GRID, **kwargs})


def test_loops_that_are_not_the_tables_are_refused(seed):
    table, records = seed
    with pytest.raises(InputError, match="the loops are at 0, 0.2 A, the table at 0, 0.2, 0.4"):
        make_plan(table, mrid.RecordSet([r for r in records if r.current <= 0.2]), candidates=SMALL_GRID)


def test_grid_and_range_specs_parse():
    assert parse_candidates("amplitude=0.005,0.01; frequency=1 2;current=0") == {
        "amplitude": [0.005, 0.01], "frequency": [1.0, 2.0], "current": [0.0]}
    assert parse_range("velocity=0.15,amplitude=0.01,frequency=0.5:3,current=1") == {
        "velocity": (0.0, 0.15), "amplitude": (0.0, 0.01), "frequency": (0.5, 3.0), "current": (1.0, 1.0)}
    with pytest.raises(InputError, match="candidates: 'frequency' needs finite values|frequency needs finite"):
        parse_candidates("frequency=0")
    with pytest.raises(InputError, match="is not key=v1,v2"):
        parse_candidates("amplitude")


def test_a_failed_plan_leaves_an_existing_output(seed, tmp_path):
    table, _ = seed
    params, out = tmp_path / "seed.json", tmp_path / "plan.csv"
    table.write(params)
    out.write_text("keep\n")
    result = CliRunner().invoke(main, ["plan", str(params), "src/mrid/data/seed_gearbox.h5", "--for", "zeta",
                                       "-o", str(out)])
    assert result.exit_code == 2 and "objective 'zeta'" in result.output
    assert out.read_text() == "keep\n"


# ---- the report --------------------------------------------------------------------------------------

def test_report_section_lists_three_tests_and_draws_them(seed):
    from mrid.report import plan_section

    table, records = seed
    plan = make_plan(table, records, candidates=SMALL_GRID, budget=3)
    html = plan_section(table, plan)
    assert html.count("<tr><td") == 3 and "<img" in html and "linearised prediction" in html
    drawn = planned_inputs(table, plan)
    assert [p.label for p in drawn] == ["plan 1", "plan 2", "plan 3"] and {p.source for p in drawn} == {"planned"}
    assert plan_section(table, "No test plan: why") == "<p>No test plan: why</p>"


def test_the_rigs_moving_average_goes_into_the_candidates(poor_damper):
    """Loops that declare the rig's filter (as the UTFSM files do: 0.1 of a period, in seconds) give
    candidates filtered the same way, whatever their frequency."""
    from mrid.planning import _candidate_information, _candidate_records, _information

    _, table, records = poor_damper
    declared = mrid.RecordSet([LoopRecord(r.time, r.displacement, r.load, r.current, r.kind, r.velocity, r.test,
                                          r.frequency, r.amplitude, {"moving_average": f"{0.1 / r.frequency:g}s"})
                               for r in records])
    info, plain = _information(table, declared), _information(table, records)
    assert info.filter_cycles == pytest.approx(0.1) and plain.filter_cycles is None
    candidate = Candidate(0.008, 0.5, 0.5)
    (rec,) = _candidate_records(info, [candidate])
    assert rec.metadata["moving_average"] == "0.1cycle"
    (filtered,), (unfiltered,) = (_candidate_information(i, [candidate], False) for i in (info, plain))
    # a tenth of a period rounds the loop's corners: less information on the shape, not none
    assert 0.0 < np.trace(filtered.matrix) < np.trace(unfiltered.matrix)


def test_a_huge_candidate_grid_is_refused_before_it_is_built():
    from mrid.planning import MAX_CANDIDATES, candidate_grid

    side = int(MAX_CANDIDATES ** 0.5) + 2
    grid = {"amplitude": list(np.linspace(1e-3, 1e-2, side)), "frequency": list(np.linspace(0.5, 5, side)),
            "current": [0.0]}
    with pytest.raises(InputError, match="more than"):
        candidate_grid(None, [], grid)
