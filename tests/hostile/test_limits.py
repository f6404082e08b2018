"""The boundary checks of mrid.limits and the numeric guards behind them (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from mrid import limits
from mrid.exceptions import ComputationError, ExtrapolationError, InputError, SimulationError
from mrid.models import get_model
from mrid.tables import ParameterTable, seed_table


def test_json_depth_skips_strings_and_counts_nesting():
    assert limits.json_depth('{"a": [1, {"b": "[[[[["}]}') == 3
    assert limits.json_depth("[]") == 1 and limits.json_depth("3") == 0
    with pytest.raises(InputError, match="x.json: JSON nested 65 levels deep"):
        limits.json_loads("[" * 65 + "]" * 65, "x.json")
    assert limits.json_depth(str(limits.json_loads("[" * 64 + "]" * 64, "x.json"))) == 64


def test_json_loads_refuses_bare_constants_and_huge_integers():
    with pytest.raises(InputError, match="NaN, which is not valid JSON"):
        limits.json_loads('{"a": NaN}', "t.json")
    with pytest.raises(InputError, match="t.json: not usable JSON"):
        limits.json_loads("9" * 5000, "t.json")


@pytest.mark.parametrize("pattern", [r"(?P<test>[^.].*?)(\.[^.]*)?", r"(?P<current>[0-9x]+)A\.txt",
                                     r"run-(?P<test>\w)_I(?P<current>[0-9p]+)\.dat", r"(ab)+c", r"(a|b)*"])
def test_ordinary_patterns_pass(pattern):
    assert limits.safe_pattern(pattern, "dir") == pattern


@pytest.mark.parametrize("pattern", [r"(a+)+", r"(?P<current>(\d*)*)A", r"(x\w{1,}y?)*", r"(a*b?){2,}"])
def test_nested_repeats_are_refused(pattern):
    with pytest.raises(InputError, match="exponential time"):
        limits.safe_pattern(pattern, "dir")


def test_line_length_is_checked_across_block_boundaries(tmp_path):
    path = tmp_path / "f.txt"
    path.write_bytes(b"1 2\n" * 10 + b"x" * (5 * 2**20) + b"\n")  # the long line spans two 4 MiB blocks
    with pytest.raises(InputError, match="line 11 is longer than"):
        limits.max_line_bytes(path)
    path.write_bytes(b"1 2\n" * 1000)
    limits.max_line_bytes(path)


def test_regular_file_names_what_the_path_is(tmp_path):
    with pytest.raises(InputError, match="is a directory, not a regular file"):
        limits.regular_file(tmp_path)
    (tmp_path / "e").write_text("")
    with pytest.raises(InputError, match="e: empty file"):
        limits.regular_file(tmp_path / "e")


def test_samples_and_steps_name_the_limit():
    with pytest.raises(InputError, match=r"r: velocity = 1e\+200 SI at sample 2 is outside mrid's dynamic range"):
        limits.samples_in_range("velocity", np.array([0.0, 1.0, 1e200]), "r")
    with pytest.raises(InputError, match=r"time step 1e-12 s at sample 1 is below"):
        limits.time_steps(np.array([0.0, 1e-12, 1.0]), "r")
    limits.samples_in_range("x", np.array([-1e12, 1e12]), "r")  # the limit itself is accepted


def test_model_output_that_overflows_is_an_error():
    m = get_model("bouc-wen")(alpha=100.0, c=0.1, A=1.0, beta=300.0, gamma=100.0)
    t = np.arange(2001) * 1e300  # the velocity from these steps overflows
    x = 0.1 * np.sin(np.linspace(0.0, 4 * np.pi, 2001))
    with pytest.raises(SimulationError, match="BoucWen: output is not finite"):
        m.torque(t, x)


def test_extrapolation_beyond_the_bounds_is_a_failed_computation():
    table = seed_table()
    with pytest.raises(ComputationError, match=r"alpha extrapolated to -5 A is -?\d.*outside its bounds \[0, "):
        table.parameters_at(-5.0, method="linear", out_of_range="extrapolate")
    ok = table.parameters_at(1.05, method="linear", out_of_range="extrapolate")
    assert ok["alpha"][0] > table.values["alpha"][-1]  # alpha grows with current: continued upwards


def test_constant_table_refuses_outside_its_range():
    t = seed_table()
    values = {n: np.full(3, v[3]) for n, v in t.values.items()}
    constant = ParameterTable("bouc-wen", [0.2, 0.5, 0.8], values)
    with pytest.raises(ExtrapolationError, match=r"current 2 A is outside the table's range \[0.2, 0.8\] A"):
        constant.parameters_at(2.0)
    assert constant.parameters_at(2.0, out_of_range="clamp")["alpha"][0] == values["alpha"][0]


@pytest.mark.parametrize("offset", [-1e4, -50.0, 1e8])
def test_exp_sat_law_is_the_same_far_from_zero(offset):
    """The saturating law a + b*exp(-I/I_s) does not depend on where the currents sit."""
    t = seed_table()
    near = t.parameters_at([0.35, 1.0], method="exp-sat")["alpha"]
    shifted = ParameterTable("bouc-wen", t.currents + offset, t.values)
    far = shifted.parameters_at([offset + 0.35, offset + 1.0], method="exp-sat")["alpha"]
    np.testing.assert_allclose(far, near, rtol=1e-6)


def test_signature_sniffing_never_opens_a_fifo(tmp_path):
    import os

    from mrid.loops import loop_format
    from mrid.loops.hdf5_io import is_hdf5

    os.mkfifo(tmp_path / "pipe")
    assert is_hdf5(tmp_path / "pipe") is False  # would block forever if it opened the FIFO
    assert loop_format(tmp_path / "pipe") == "csv"


def test_prediction_report_lists_records_outside_the_range():
    from mrid.fitting import predict
    from mrid.loops import LoopRecord, RecordSet

    t = np.arange(0.0, 3.0, 1e-3)
    x = 0.05 * np.sin(2 * np.pi * t)
    table = seed_table()
    records = RecordSet([LoopRecord(t, x, table.model(i, clamp=True).torque(t, x), i, test=f"r{i:g}")
                         for i in (0.5, 1.2)])
    result = predict(table, records, out_of_range="clamp")
    assert [s["outside_range"] for s in result.summary()] == [False, True]
    assert result.report().splitlines()[-1] == "outside the table's current range (clamp): r1.2"
    assert result.records[1].nrmse < 1e-3  # the clamped 1 A model is what made the data
