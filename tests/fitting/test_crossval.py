"""Held-out scoring, cross-validation folds and the model comparison (mrid.crossval)."""

import json
import logging

import numpy as np
import pytest
from click.testing import CliRunner
from synthetic_bouc_wen import make_loops, seed_truth_dict

import mrid.crossval as cv_module
from mrid.cli import main
from mrid.crossval import (
    compare_models,
    cross_validate,
    excitation_label,
    fit_holdout,
    group_records,
    information_criteria,
    select_holdout,
)
from mrid.exceptions import InputError
from mrid.fitting import fit_global, predict
from mrid.loops import RecordSet, write_loops


def _device(seed=5, amplitudes=(0.12, 0.17453292519943295), frequency=1.0):
    """Seed-Table-1 loops at three currents and two excitations (amplitude [rad], 1 Hz), 1 % noise."""
    t = seed_truth_dict()
    pick = slice(0, 7, 3)  # 0, 0.5, 1 A
    records = []
    for k, amp in enumerate(amplitudes):
        recs, _ = make_loops(t["currents"][pick], t["alpha"][pick], t["c"][pick], A=t["A"], beta=t["beta"],
                             gamma=t["gamma"], amplitude=amp, frequency=frequency, seed=seed + k, cycles=3.0)
        records += [r.with_(test=f"{amp:.3g}rad_{r.current:g}A", amplitude=amp) for r in recs]
    return RecordSet(records)


@pytest.fixture(scope="module")
def device():
    return _device()


def test_excitation_groups_hold_every_current_of_one_amplitude(device):
    groups = group_records(device, "test")
    assert list(groups) == ["0.12rad@1Hz", "0.175rad@1Hz"]
    assert all(len(v) == 3 for v in groups.values())
    assert excitation_label(device[0]) == "0.12rad@1Hz"
    assert len(group_records(device, "record")) == 6
    assert list(group_records(device, "current")) == ["0A", "0.5A", "1A"]
    with pytest.raises(InputError, match="by must be one of"):
        group_records(device, "amplitude")


def test_nominal_excitation_from_the_reader_wins(device):
    r = device[0].with_(metadata={"nominal": {"amplitude": 0.005, "frequency": 3.0}})
    assert excitation_label(r) == "0.005rad@3Hz"
    assert excitation_label(device[0].with_(amplitude=None)) == device[0].test  # unknown: the record alone


def test_holdout_spec_by_test_and_current(device):
    assert select_holdout(device, "current=0.5") == ["0.12rad_0.5A", "0.175rad_0.5A"]
    assert select_holdout(device, "0.12rad_0A, current=0") == ["0.12rad_0A", "0.175rad_0A"]
    with pytest.raises(InputError, match="no test 'nope'"):
        select_holdout(device, "nope")
    with pytest.raises(InputError, match="no record at 0.3 A"):
        select_holdout(device, "current=0.3")
    with pytest.raises(InputError, match="every record is held out"):
        select_holdout(device, "current=0,current=0.5,current=1")


def test_holdout_scores_equal_an_independent_predict(device):
    held = fit_holdout(device, "0.12rad_0.5A,current=1", "bouc-wen")
    train = RecordSet([r for r in device if r.test != "0.12rad_0.5A" and r.current != 1.0])
    independent = fit_global(train, "bouc-wen")
    np.testing.assert_array_equal(held.fit.values["alpha"], independent.values["alpha"])
    again = predict(independent.table(out_of_range="clamp"), RecordSet([r for r in device if r.test not in
                                                                       {x.test for x in train}]))
    assert [r.test for r in held.prediction.records] == ["0.12rad_0.5A", "0.12rad_1A", "0.175rad_1A"]
    for a, b in zip(held.prediction.records, again.records, strict=True):
        assert a.rmse == b.rmse and a.rmse_over_max == b.rmse_over_max and a.nrmse == b.nrmse
        np.testing.assert_array_equal(a.predicted, b.predicted)
    assert held.fit.currents.tolist() == [0.0, 0.5]
    # a Bouc-Wen device with 1 % noise: an unseen amplitude at a fitted current is predicted near the
    # noise floor (RMSE/max ~ 0.01); 1 A, beyond the fitted currents, is not (held at 0.5 A's values)
    first, *beyond = held.prediction.records
    assert first.rmse_over_max < 0.015
    assert all(r.rmse_over_max > 0.1 for r in beyond)


def test_folds_never_see_their_held_out_records(device, monkeypatch):
    """Record what every fold's fit receives; then poison the held-out records and refit."""
    seen = []
    real_split = cv_module._split

    def spy(records, held_out, label, model, options, out_of_range="clamp"):
        task = real_split(records, held_out, label, model, options, out_of_range)
        seen.append(task)
        return task

    monkeypatch.setattr(cv_module, "_split", spy)
    result = cross_validate(device, "bouc-wen", by="test", workers=1)
    for task, fold in zip(seen, result.folds, strict=True):
        train_ids, held_ids = {r.test for r in task.train}, {r.test for r in task.held_out}
        assert not train_ids & held_ids and train_ids | held_ids == {r.test for r in device}
        assert set(fold.fit.records[k].test for k in range(len(fold.fit.records))) == train_ids
        assert set(fold.held_out_tests) == held_ids
    # poisoning the held-out records (a wild load) leaves every training fit unchanged
    for fold in result.folds:
        held = set(fold.held_out_tests)
        poisoned = RecordSet([r.with_(load=r.load * 50 + 1e3) if r.test in held else r for r in device])
        refit = cross_validate(poisoned, "bouc-wen", groups={fold.label: fold.held_out_tests}, workers=1)
        np.testing.assert_array_equal(refit.folds[0].fit.values["alpha"], fold.fit.values["alpha"])
        np.testing.assert_array_equal(refit.folds[0].fit.values["beta"], fold.fit.values["beta"])
        assert refit.folds[0].rmse_over_max > 10 * fold.rmse_over_max  # ... while the score sees the poison


def test_cross_validation_means_and_outputs(device):
    calls = []

    def counting_map(func, tasks):  # any map-shaped scheduler runs the folds
        tasks = list(tasks)
        calls.append(len(tasks))
        return [func(t) for t in tasks]

    result = cross_validate(device, "bouc-wen", by="test", map_function=counting_map)
    assert calls == [2]
    per_record = [r.rmse_over_max for f in result.folds for r in f.prediction.records]
    assert result.rmse_over_max == pytest.approx(np.mean(per_record))
    assert result.nrmse == pytest.approx(np.sqrt(np.mean([r.nrmse ** 2 for r in result.held_out_records])))
    # the larger amplitude is outside the smaller's envelope: the fold extrapolates in amplitude
    assert result.fold("0.175rad@1Hz").prediction.in_envelope == [False] * 3
    assert result.fold("0.12rad@1Hz").prediction.in_envelope == [True] * 3  # a smaller amplitude: inside
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["by"] == "test" and [f["fold"] for f in d["folds"]] == ["0.12rad@1Hz", "0.175rad@1Hz"]
    assert [r["in_envelope"] for r in d["folds"][1]["held_out"]] == [False] * 3
    frame = result.to_pandas()
    assert len(frame) == 6 and set(frame["fold"]) == {"0.12rad@1Hz", "0.175rad@1Hz"}
    text = result.report()
    assert "leave one excitation" in text and "0.175rad@1Hz" in text
    with pytest.raises(InputError, match="only one group"):
        cross_validate(device.select(current=0.5), "bouc-wen", by="current", workers=1)


def test_information_criteria_and_leaderboard(device):
    comparison = compare_models(device, ["bingham", "bouc-wen"], by="current", workers=1)
    labels = [r["label"] for r in comparison.rows]
    assert labels == ["bouc-wen", "bingham"]  # Bouc-Wen data: the Bouc-Wen model predicts best
    bw = fit_global(device, "bouc-wen")
    k = len(bw.labels)
    aic, bic, n = information_criteria(bw.records, k)
    ssr = sum(int(r.mask.sum()) * r.nrmse ** 2 for r in bw.records)
    assert k == 9  # alpha, c at 3 currents; beta, gamma and the load offset f0 shared
    assert aic == pytest.approx(n * np.log(ssr / n) + 2 * k) and bic - aic == pytest.approx(k * (np.log(n) - 2))
    assert (bw.aic, bw.bic, bw.ndata, bw.nvarys) == (aic, bic, n, k)  # the fit's own statistics
    # the leaderboard scores the fitted table at the full rate: the fit's own samples here
    row = next(r for r in comparison.rows if r["label"] == "bouc-wen")
    assert row["n_samples"] == n and row["aic"] == pytest.approx(aic, rel=1e-9)
    # ... and with a decimated fit, still on every sample (criteria comparable across settings)
    decimated = compare_models(device, [("bw/50", "bouc-wen", {"samples_per_cycle": 50})], by="current", workers=1)
    assert decimated.rows[0]["n_samples"] == n
    assert set(comparison.to_pandas().columns) >= {"n_parameters", "train_nrmse", "cv_rmse_over_max", "aic",
                                                    "bic", "fit_time_s"}
    assert "model comparison" in comparison.report()


def test_cli_cv_compare_and_holdout(device, tmp_path):
    loops = tmp_path / "loops.h5"
    write_loops(device, loops)
    runner = CliRunner()
    res = runner.invoke(main, ["-q", "cv", str(loops), "--by", "current", "--workers", "1",
                               "-o", str(tmp_path / "cv.csv")])
    assert res.exit_code == 0, res.output
    assert "held-out NRMSE" in res.output
    head = (tmp_path / "cv.csv").read_text().splitlines()[0]
    assert "current[A]" in head and "rmse[N*m]" in head and "fit_time[s]" in head
    res = runner.invoke(main, ["-q", "fit", str(loops), "--holdout", "0.12rad_0.5A", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert [r["test"] for r in d["holdout"]] == ["0.12rad_0.5A"] and d["holdout"][0]["rmse_over_max"] < 0.03
    assert "0.12rad_0.5A" not in [r["test"] for r in d["records"]]
    assert d["holdout_rmse_over_max"] == d["holdout"][0]["rmse_over_max"]
    res = runner.invoke(main, ["-q", "fit", str(loops), "--holdout", "nope"])
    assert res.exit_code == 2 and "mrid: error: holdout: no test 'nope'" in res.output
    res = runner.invoke(main, ["-q", "compare", str(loops), "--models", "bouc-wen,bingham", "--by", "current",
                               "--workers", "1", "--json"])
    assert res.exit_code == 0, res.output
    assert [r["label"] for r in json.loads(res.output)["leaderboard"]] == ["bouc-wen", "bingham"]
    res = runner.invoke(main, ["-q", "compare", str(loops), "--models", "bouc-wen,nosuch"])
    assert res.exit_code == 2 and "mrid: error:" in res.output


def test_compare_scores_a_separate_test_set_it_never_fits(device, tmp_path):
    # a faster excitation (2 Hz, so twice the peak velocity) of the same device: never fitted
    fast = _device(seed=11, amplitudes=(0.15,), frequency=2.0)
    with_test = compare_models(device, ["bouc-wen", "bingham"], by="current", test_records=fast, workers=1)
    without = compare_models(device, ["bouc-wen", "bingham"], by="current", workers=1)
    for a, b in zip(with_test.rows, without.rows, strict=True):
        # the test set changes no fit: same train error, same folds
        assert a["train_nrmse"] == b["train_nrmse"] and a["cv_rmse_over_max"] == b["cv_rmse_over_max"]
    bw = next(r for r in with_test.rows if r["model"] == "bouc-wen")
    bingham = next(r for r in with_test.rows if r["model"] == "bingham")
    # the right model extrapolates in velocity to the noise floor (1 % noise); Bingham does not
    assert bw["test_rmse_over_max"] < 0.02 < bingham["test_rmse_over_max"]
    assert [r.test for r in bw["test_prediction"].records] == [r.test for r in fast]
    assert not any(bw["test_prediction"].in_envelope)  # 2x the fitted velocity: outside, flagged
    d = with_test.to_dict()
    assert [r["test"] for r in d["leaderboard"][0]["test_records"]] == [r.test for r in fast]
    assert "test RMSE/max" in with_test.report() and "test_prediction" not in with_test.to_pandas().columns
    # the command line: --test, and a test set of the other kind refused
    loops, test = tmp_path / "loops.h5", tmp_path / "fast.h5"
    write_loops(device, loops)
    write_loops(fast, test)
    res = CliRunner().invoke(main, ["-q", "compare", str(loops), "--models", "bouc-wen", "--by", "current",
                                    "--workers", "1", "--test", str(test), "--json"])
    assert res.exit_code == 0, res.output
    row = json.loads(res.output)["leaderboard"][0]
    assert row["test_rmse_over_max"] == pytest.approx(bw["test_rmse_over_max"], rel=1e-9)
    linear = RecordSet([r.with_(kind="linear") for r in fast])
    with pytest.raises(InputError, match="test loops are linear"):
        compare_models(device, ["bingham"], by="current", test_records=linear, workers=1)


def test_a_grouping_that_degenerates_says_so(device):
    # every excitation different: "by test" holds out one record per fold, and says so
    unique = RecordSet([r.with_(amplitude=r.amplitude * (1 + 0.01 * k)) for k, r in enumerate(device)])
    assert all(len(v) == 1 for v in group_records(unique, "test").values())
    folds = {"two": [device[0].test], "three": [device[1].test]}
    calls = []

    def serial(func, tasks):
        calls.append(1)
        return [func(t) for t in tasks]

    result = cross_validate(unique, "bouc-wen", by="test", map_function=serial, groups=None)
    assert calls == [1]
    assert "leave one excitation (all its currents) out, which here is leave one record out" in result.report()
    assert "each of the 6 folds holds out one record" in result.report()
    grouping = result.to_dict()["grouping"]
    assert grouping["degenerate"] and grouping["holds_out"] == "record" and grouping["by"] == "test"
    # a grouping that holds what it says carries no note; given folds never do
    honest = cross_validate(device, "bouc-wen", by="test", workers=1)
    assert honest.note == "" and not honest.to_dict()["grouping"]["degenerate"]
    assert honest.ran_on == "serial" and "serial" in honest.report()
    assert cross_validate(device, "bouc-wen", groups=folds, workers=1).note == ""


def test_folds_on_a_local_cluster_equal_the_serial_folds(device, tmp_path):
    pytest.importorskip("distributed")
    serial = cross_validate(device, "bouc-wen", by="current", workers=1)
    parallel = cross_validate(device, "bouc-wen", by="current", workers=2)
    assert parallel.ran_on == "dask local cluster, 2 workers" and serial.ran_on == "serial"
    assert [f.label for f in parallel.folds] == [f.label for f in serial.folds]
    for a, b in zip(serial.folds, parallel.folds, strict=True):
        for name in a.fit.values:
            np.testing.assert_array_equal(a.fit.values[name], b.fit.values[name])
        assert [r.nrmse for r in a.prediction.records] == [r.nrmse for r in b.prediction.records]
    assert parallel.nrmse == serial.nrmse and parallel.rmse_over_max == serial.rmse_over_max
    # the command line's default: a worker per core, the cluster's own log lines kept off stderr
    loops = tmp_path / "loops.h5"
    write_loops(device, loops)
    res = CliRunner().invoke(main, ["-q", "cv", str(loops), "--by", "current", "--json"])
    assert res.exit_code == 0, res.output
    assert "Scheduler at" not in res.stderr and "Nanny" not in res.stderr
    assert logging.getLogger("distributed").level == logging.WARNING  # distributed's import sets INFO
    assert json.loads(res.stdout)["held_out_nrmse"] == pytest.approx(serial.nrmse, rel=1e-12)
    with pytest.raises(InputError, match="workers must be at least 1"):
        cross_validate(device, "bouc-wen", by="current", workers=0)
