"""Cross-validation of one long varying-command test cut into time blocks (issue 20)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from spencer1997_synthetic import V_MAX, random_displacement, switching_command

from mrid.cli import main
from mrid.crossval import cross_validate, time_blocks
from mrid.exceptions import InputError
from mrid.loops import LoopRecord
from mrid.loops.csv_io import write_csv
from mrid.tables import ParameterTable


def _bouc_wen_random(n=8000, seed=4):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    x = random_displacement(n, rng, fs=1000.0, band=8.0, rms=0.05)
    cmd = switching_command(n, rng, fs=1000.0, hold=(0.05, 0.3)) / V_MAX
    # an MR device's yield displacement is small against the stroke (here 0.018 rad against
    # 0.05 rad RMS): z forgets its state within a block's burn-in, so blocks start from rest
    values = {"alpha": [20.0, 60.0], "c": [0.5, 1.5], "A": [1.0, 1.0], "beta": [2000.0, 2000.0],
              "gamma": [1000.0, 1000.0], "n": [2.0, 2.0], "f0": [0.1, 0.1]}
    truth = ParameterTable("bouc-wen", [0.0, 1.0], values, method="linear", command_filter={"eta": 50.0})
    f = truth.simulate(t, x, cmd, envelope=False)
    sigma = 0.005 * float(np.std(f))
    return LoopRecord(time=t, displacement=x, load=f + sigma * rng.standard_normal(n), current=0.5,
                      current_trace=cmd, varying_command=True, test="random"), sigma


def test_blocks_cut_a_record_in_time_order():
    rec, _ = _bouc_wen_random(1000)
    blocks, by = time_blocks([rec], "block:4")
    assert by == "record" and [b.test for b in blocks] == [f"random#block{k}" for k in range(1, 5)]
    np.testing.assert_array_equal(np.concatenate([b.time for b in blocks]), rec.time)
    assert all(b.varying_command for b in blocks)
    with pytest.raises(InputError, match="block:N"):
        time_blocks([rec], "block:1")


def test_leave_one_block_out_predicts_at_the_noise_floor(tmp_path):
    rec, sigma = _bouc_wen_random()
    cv = cross_validate([rec], "bouc-wen", by="block:3")
    assert cv.by == "block:3"
    assert len(cv.folds) == 3
    for fold in cv.folds:
        for r in fold.prediction.records:
            assert r.rmse <= 3.0 * sigma  # unseen blocks, near the noise (each starts from rest)
    write_csv([rec], tmp_path / "random.csv")
    res = CliRunner().invoke(main, ["cv", str(tmp_path / "random.csv"), "--by", "block:3"])
    assert res.exit_code == 0, res.output
    assert "time block" in res.output
    bad = CliRunner().invoke(main, ["cv", str(tmp_path / "random.csv"), "--by", "block:x"])
    assert bad.exit_code == 2 and "block:N" in bad.output


def test_the_report_draws_a_random_test_against_time(tmp_path):
    from mrid.loops import RecordSet
    from mrid.report import build_report

    rec, _ = _bouc_wen_random(3000)
    report = build_report(RecordSet([rec]), "bouc-wen")
    html = report.to_html()
    assert "force and command against time" in html or "torque and command against time" in html
