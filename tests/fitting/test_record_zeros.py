"""Zeros per record (issue 23, item 3): a force zero per file fitted inside the variable
projection, a displacement zero where the model can tell it, held-out files' zeros."""

import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from per_file_zeros import DISPLACEMENT_ZEROS, SIGMA, STIFFNESS, ZEROS, read_files, write_files

from mrid.cli import main
from mrid.crossval import cross_validate
from mrid.envelope import EnvelopeWarning
from mrid.exceptions import InputError
from mrid.fitting import fit_global, predict
from mrid.fitting.zeros import from_separate_files, parse_per_record
from mrid.loops import RecordSet
from mrid.tables import read_table


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_files(tmp_path_factory.mktemp("files"))


@pytest.fixture(scope="module")
def records(folder):
    return read_files(folder)


@pytest.fixture(scope="module")
def per_record_fit(records):
    return fit_global(records, "dahl", per_record="f0")


def test_records_of_a_folder_come_from_separate_files(records):
    assert from_separate_files(records)
    assert not from_separate_files(RecordSet([records[0]]))


def test_a_zero_per_file_is_recovered_with_the_device(per_record_fit):
    fit = per_record_fit
    # the load zero of each file holds its sensor zero and the stiffness times its displacement zero
    expected = {t: ZEROS[t] - STIFFNESS * DISPLACEMENT_ZEROS[t] for t in ZEROS}
    for test, zero in fit.zeros.items():
        assert zero == pytest.approx(expected[test], abs=4.0), test  # 1 % noise of ~700 N peak-to-peak
    assert fit.values["sigma"][0] == pytest.approx(SIGMA, rel=0.01)
    assert fit.values["k"][0] == pytest.approx(STIFFNESS, rel=0.05)
    np.testing.assert_allclose(fit.values["f_d"], [250.0, 600.0, 950.0], rtol=0.01)
    assert fit.fixed["f0"] == 0.0  # the zeros carry the offset
    assert fit.nrmse < 0.0105  # the noise (1 % of peak-to-peak)
    assert "zero[N]" in fit.report() and fit.to_dict()["record_zeros"] == fit.zeros


def test_one_shared_offset_cannot_follow_the_files_and_says_which_option_can(records, per_record_fit):
    shared = fit_global(records, "dahl", per_record="none")
    assert shared.nrmse > 5 * per_record_fit.nrmse
    assert not shared.zeros
    assert any("--per-record f0 fits a zero per record" in w for w in shared.warnings)
    assert not any("offset differs" in w for w in per_record_fit.warnings)


def test_a_displacement_zero_does_what_the_model_says(records):
    # Dahl: x enters through k*x, so a displacement zero is a load offset: the load zero holds it
    dahl = fit_global(records, "dahl", per_record="x0")
    assert dahl.zeros and any("fitted as a load zero per record" in w for w in dahl.warnings)
    # Bouc-Wen: x enters only through its changes, so a displacement zero changes nothing
    bw = fit_global(records, "bouc-wen", per_record="f0,x0", n_starts=1)
    assert bw.zeros and any("changes nothing; not fitted" in w for w in bw.warnings)
    with pytest.raises(InputError, match="x0 .* is not supported for tanh"):
        fit_global(records, "tanh", per_record="x0")


def test_bad_requests_name_the_option(records):
    with pytest.raises(InputError, match="'z0' is not a zero mrid fits per record"):
        parse_per_record("f0,z0")
    with pytest.raises(InputError, match="replaces dahl's offset 'f0', which is also given as fixed"):
        fit_global(records, "dahl", per_record="f0", fixed={"f0": 0.0})
    with pytest.raises(InputError, match="also given as per_current"):
        fit_global(records, "dahl", per_record="f0", per_current=["f0"])


def test_the_table_drops_the_zeros_and_predict_estimates_a_held_out_files_zero(records, per_record_fit, tmp_path):
    train = RecordSet([r for r in records if r.test != "c1"], records.metadata)
    held = RecordSet([r for r in records if r.test == "c1"], records.metadata)
    fit = fit_global(train, "dahl", per_record="f0")
    path = tmp_path / "p.json"
    fit.table().write(path)
    table = read_table(path)
    assert list(table.metadata["fit"]["per_record"]) == ["f0"]  # frozen: a tuple
    assert all("f0[" not in n for n in table.covariance["parameters"])
    with pytest.warns(EnvelopeWarning, match="frequency"):  # 4 Hz at 0.5 A only in the held-out file
        estimated = predict(table, held)
    [zero] = estimated.zeros
    assert zero == pytest.approx(ZEROS["c1"] - STIFFNESS * DISPLACEMENT_ZEROS["c1"], abs=5.0)
    assert estimated.records[0].nrmse < 0.011
    assert "load zero of each record estimated from its own samples" in estimated.report()
    assert "the table was fitted with a zero per record" in estimated.report()
    assert estimated.summary()[0]["load_zero"] == zero
    with pytest.warns(EnvelopeWarning):
        as_is = predict(table, held, zeros="table")
    assert not as_is.zeros and as_is.records[0].nrmse > 0.05  # a 100 N zero on ~1500 N peak-to-peak
    with pytest.raises(InputError, match="zeros must be"):
        predict(table, held, zeros="yes")


def test_cross_validation_prefers_a_zero_per_file_when_the_files_carry_zeros(records):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        shared = cross_validate(records, "dahl", by="test", per_record="none", workers=1)
        per_file = cross_validate(records, "dahl", by="test", per_record="f0", workers=1)
    assert per_file.nrmse < 0.012 < 0.05 < shared.nrmse


def test_cli_fit_and_predict_with_zeros_per_file(folder, tmp_path):
    runner = CliRunner()
    pattern = r"(?P<test>[a-c][0-9])_(?P<current>[0-9.]+)A\.csv"
    out = tmp_path / "p.json"
    res = runner.invoke(main, ["-q", "fit", str(folder), "--pattern", pattern, "--kind", "linear", "--model", "dahl",
                               "--per-record", "f0", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert set(summary["record_zeros"]) == set(ZEROS)
    res = runner.invoke(main, ["-q", "predict", str(out), str(folder / "c1_0.5A.csv"), "--kind", "linear",
                               "--current", "0.5"])
    assert res.exit_code == 0, res.output
    assert "load zero of each record estimated" in res.output
    res = runner.invoke(main, ["-q", "fit", str(folder), "--pattern", pattern, "--kind", "linear",
                               "--per-record", "y0"])
    assert res.exit_code == 2 and "mrid: error:" in res.output and "'y0'" in res.output
