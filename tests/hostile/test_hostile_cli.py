"""Hostile and extreme inputs through the command line (issue 15).

Each case writes its file, runs ``mrid`` in a subprocess killed after 30 s, and asserts
the exit status (2 bad input, 1 failed computation), exactly one ``mrid: error:``
line naming what is wrong, no traceback, peak memory under 1 GiB and no temporary
file left behind.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hostile_files import (
    deep_json,
    write_constant_table,
    write_huge_declared_hdf5,
    write_loop_csv,
    write_loop_csv_with_velocity,
    write_loops_hdf5,
    write_table_hdf5,
    write_table_json,
)
from hostile_run import assert_one_line_error, leftovers, run


def _fifo(tmp: Path, name: str) -> Path:
    path = tmp / name
    os.mkfifo(path)
    return path


def _good_table(tmp: Path) -> Path:
    return write_table_json(tmp / "good.json")


# (id, build(tmp) -> argv, exit status, fragments of the error line)
CASES = [
    # --- hangs -------------------------------------------------------------------------
    ("velocity-1e200", lambda d: ["fit", write_loop_csv_with_velocity(d / "v.csv", 70, 1e200)],
     2, ["v.csv", "velocity", "dynamic range"]),
    ("time-step-1e-300", lambda d: ["fit", write_loop_csv(d / "t.csv", scale={"time": 1e-300})],
     2, ["t.csv", "time step", "1e-09 s"]),
    ("time-scaled-1e-320", lambda d: ["ceq", write_loop_csv(d / "t.csv", scale={"time": 1e-320})],
     2, ["t.csv", "time"]),
    ("fifo-loops-ceq", lambda d: ["ceq", _fifo(d, "loops.csv")], 2, ["loops.csv", "FIFO"]),
    ("fifo-loops-fit", lambda d: ["fit", _fifo(d, "loops.h5")], 2, ["loops.h5", "FIFO"]),
    ("fifo-params-table", lambda d: ["table", _fifo(d, "p.json"), "--current", "0.5"], 2, ["p.json", "FIFO"]),
    ("fifo-params-validate", lambda d: ["validate", _fifo(d, "p.json"), "--scenario", "step"],
     2, ["p.json", "FIFO"]),
    ("fifo-params-predict", lambda d: ["predict", _fifo(d, "p.json"), write_loop_csv(d / "l.csv")],
     2, ["p.json", "FIFO"]),
    ("fifo-loops-predict", lambda d: ["predict", _good_table(d), _fifo(d, "l.csv")], 2, ["l.csv", "FIFO"]),
    ("nested-quantifier-regex", lambda d: _regex_case(d), 2, ["pattern", "exponential"]),
    # --- memory from small files ----------------------------------------------------------
    ("hdf5-loops-declares-1e9", lambda d: ["ceq", write_huge_declared_hdf5(d / "big.h5")],
     2, ["big.h5", "datasets declare", "values"]),
    ("hdf5-table-declares-1e9", lambda d: ["table", write_huge_declared_hdf5(d / "bigt.h5", table=True),
                                           "--current", "0.5"], 2, ["bigt.h5", "datasets declare", "values"]),
    ("rig-file-one-10MB-line", lambda d: _long_line_dir(d), 2, ["run_1A.txt", "line 1", "bytes"]),
    ("dev-zero-params", lambda d: ["table", "/dev/zero", "--current", "0.5"], 2, ["/dev/zero", "character device"]),
    ("dev-zero-loops", lambda d: ["ceq", "/dev/zero"], 2, ["/dev/zero", "character device"]),
    ("huge-table-file", lambda d: ["table", _huge_table(d), "--current", "0.5"], 2, ["huge.json", "bytes"]),
    # --- tracebacks for input mistakes ----------------------------------------------------
    ("header-200KiB", lambda d: ["ceq", _long_header(d)], 2, ["head.csv", "header line"]),
    ("deep-json-table", lambda d: ["table", _write(d / "deep.json", deep_json(100000)), "--current", "0.5"],
     2, ["deep.json", "nested"]),
    ("deep-json-metadata", lambda d: ["table", _deep_metadata(d), "--current", "0.5"], 2, ["meta.json", "nested"]),
    ("metadata-list", lambda d: ["table", write_table_json(d / "m.json", lambda t: t.update(metadata=[1])),
                                 "--current", "0.5"], 2, ["m.json", "metadata", "object"]),
    ("metadata-string", lambda d: ["table", write_table_json(d / "m.json", lambda t: t.update(metadata="x")),
                                   "--current", "0.5"], 2, ["m.json", "metadata"]),
    ("rows-of-numbers", lambda d: ["table", write_table_json(d / "r.json", lambda t: t.update(rows=[1, 2])),
                                   "--current", "0.5"], 2, ["r.json", "row 0"]),
    ("rows-of-strings", lambda d: ["table", write_table_json(d / "r.json", lambda t: t.update(rows=["a"])),
                                   "--current", "0.5"], 2, ["r.json", "row 0"]),
    ("5000-digit-integer", lambda d: ["table", _bigint_table(d), "--current", "0.5"], 2, ["int.json"]),
    ("value-is-a-string", lambda d: ["table", _string_value_table(d), "--current", "0.5"],
     2, ["s.json", "alpha", "not a number"]),
    ("table-hdf5-2d-column", lambda d: ["table", write_table_hdf5(d / "t2.h5", _two_d_alpha), "--current", "0.5"],
     2, ["t2.h5", "alpha", "shape"]),
    ("table-hdf5-short-column", lambda d: ["table", write_table_hdf5(d / "ts.h5", _short_alpha),
                                           "--current", "0.5"], 2, ["ts.h5", "alpha"]),
    ("table-hdf5-soft-link-loop", lambda d: ["table", write_table_hdf5(d / "tl.h5", _soft_loop),
                                             "--current", "0.5"], 2, ["tl.h5", "soft link"]),
    ("table-hdf5-dangling-external", lambda d: ["table", write_table_hdf5(d / "te.h5", _external),
                                                "--current", "0.5"], 2, ["te.h5", "external link"]),
    ("loops-hdf5-soft-link-loop", lambda d: ["ceq", write_loops_hdf5(d / "ll.h5", _group_soft_loop)],
     2, ["ll.h5", "soft link"]),
    ("loops-hdf5-external-link", lambda d: ["ceq", write_loops_hdf5(d / "le.h5", _group_external)],
     2, ["le.h5", "external link"]),
    ("loops-hdf5-non-utf8-test", lambda d: ["ceq", write_loops_hdf5(d / "lu.h5", _latin1_test)],
     2, ["lu.h5", "UTF-8"]),
    ("loops-hdf5-complex", lambda d: ["ceq", write_loops_hdf5(d / "lc.h5", _complex_load)],
     2, ["lc.h5", "complex"]),
    ("displacement-x1e300", lambda d: ["fit", write_loop_csv(d / "x.csv", scale={"displacement": 1e300})],
     2, ["x.csv", "displacement", "dynamic range"]),
    ("load-x1e300", lambda d: ["ceq", write_loop_csv(d / "x.csv", scale={"torque": 1e300})],
     2, ["x.csv", "torque", "dynamic range"]),
    ("displacement-x1e-300", lambda d: ["fit", write_loop_csv(d / "x.csv", scale={"displacement": 1e-300})],
     2, ["x.csv", "displacement"]),
    ("load-x1e-300", lambda d: ["fit", write_loop_csv(d / "x.csv", scale={"torque": 1e-300})],
     2, ["x.csv", "torque"]),
    ("one-load-sample-1e300", lambda d: ["fit", write_loop_csv(d / "x.csv", poke=("torque", 50, 1e300))],
     2, ["x.csv", "torque", "dynamic range"]),
    ("all-zero-load-report", lambda d: ["report", write_loop_csv(d / "z.csv", scale={"torque": 0.0}),
                                        "-o", d / "r.html"], 2, ["z.csv", "zero"]),
    ("duplicate-column-csv-table", lambda d: ["table", _duplicate_column_table(d), "--current", "0.5"],
     2, ["dup.csv", "'alpha'", "more than once"]),
    ("format-version-string", lambda d: ["table", write_table_json(d / "v.json",
                                         lambda t: t.update(format_version="1")), "--current", "0.5"],
     2, ["v.json", "'1'", "integer"]),
    ("current-inf", lambda d: ["table", _good_table(d), "--current", "inf"], 2, ["current", "finite"]),
    ("current-just-above-range", lambda d: ["table", _good_table(d), "--current", "1.0000001"],
     2, ["1.0000001 A"]),
    # --- extrapolation ----------------------------------------------------------------------
    ("constant-table-outside", lambda d: ["table", write_constant_table(d / "c.json"), "--current", "2"],
     2, ["c.json", "outside"]),
    ("extrapolated-alpha-negative", lambda d: ["table", _good_table(d), "--current", "-5", "--extrapolate",
                                               "--method", "linear"], 1, ["alpha", "-5 A"]),
    ("extrapolated-poly2-far", lambda d: ["table", _good_table(d), "--current", "1e6", "--extrapolate",
                                          "--method", "poly2"], 1, ["1000000 A", "bounds"]),
]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _regex_case(d: Path) -> list:
    folder = d / "rig"
    folder.mkdir()
    (folder / ("a" * 40 + "!")).write_text("0 0 0\n")
    return ["ceq", folder, "--columns", "time,displacement,torque", "--pattern", r"(?P<current>(a+)+)A"]


def _long_line_dir(d: Path) -> list:
    folder = d / "rig"
    folder.mkdir()
    (folder / "run_1A.txt").write_text("0.1 " * 2_600_000 + "\n")
    return ["ceq", folder, "--columns", "time,displacement,torque", "--pattern",
            r"run_(?P<current>\d)A\.txt"]


def _huge_table(d: Path) -> Path:
    path = d / "huge.json"
    with open(path, "wb") as fh:
        fh.truncate(20 * 2**20)  # sparse: 20 MiB of zeros on no disk
    return path


def _long_header(d: Path) -> Path:
    return _write(d / "head.csv", "time," + "x" * 200_000 + "\n1,2\n")


def _deep_metadata(d: Path) -> Path:
    text = json.dumps(write_table_json(d / "tmp.json") and json.loads((d / "tmp.json").read_text()))
    return _write(d / "meta.json", text.replace('"metadata": {', '"metadata": {"x": ' + deep_json(5000) + ", ", 1))


def _bigint_table(d: Path) -> Path:
    text = (write_table_json(d / "b.json")).read_text()
    return _write(d / "int.json", text.replace('"current": 0.5', '"current": ' + "9" * 5000, 1))


def _string_value_table(d: Path) -> Path:
    def edit(t):
        t["rows"][0]["alpha"] = "12"
    return write_table_json(d / "s.json", edit)


def _two_d_alpha(f):
    data = f["alpha"][()]
    del f["alpha"]
    f.create_dataset("alpha", data=np.stack([data, data]))


def _short_alpha(f):
    data = f["alpha"][()]
    del f["alpha"]
    f.create_dataset("alpha", data=data[:3])


def _soft_loop(f):
    import h5py
    f["loop_a"] = h5py.SoftLink("/loop_b")
    f["loop_b"] = h5py.SoftLink("/loop_a")


def _external(f):
    import h5py
    f["gamma_stderr"] = h5py.ExternalLink("missing.h5", "/x")


def _group_soft_loop(f, g):
    import h5py
    g["velocity"] = h5py.SoftLink("/r0/velocity")


def _group_external(f, g):
    import h5py
    g["velocity"] = h5py.ExternalLink("/etc/hostname", "/x")


def _latin1_test(f, g):
    g.attrs["test"] = np.bytes_("caf\xe9".encode("latin-1"))


def _complex_load(f, g):
    data = g["load"][()]
    del g["load"]
    g.create_dataset("load", data=data * (1 + 1j))


def _duplicate_column_table(d: Path) -> Path:
    from mrid.tables import seed_table

    seed_table().write(d / "ok.csv")
    lines = (d / "ok.csv").read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("current"))
    lines[k] = lines[k].replace("c[N*m*s/rad]", "alpha[N*m/rad]")
    (d / "dup.csv.json").write_text((d / "ok.csv.json").read_text())  # the table's header, beside it
    return _write(d / "dup.csv", "\n".join(lines) + "\n")


@pytest.mark.parametrize(("build", "status", "fragments"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_fails_in_one_line(tmp_path, build, status, fragments):
    args = build(tmp_path)
    r = run(args, tmp_path)
    assert_one_line_error(r, status, *fragments)
    assert leftovers(tmp_path) == []


def test_dollar_in_test_names_draws_literally(tmp_path):
    """Test ids with '$' (mathtext to matplotlib) in fit figures (the report: tests/test_report.py)."""
    loops = write_loop_csv(tmp_path / "d.csv", test="run $\\nosuch$ ")  # invalid mathtext
    r = run(["-q", "fit", loops, "--figures", tmp_path / "figs", "-o", tmp_path / "p.json", "--starts", "1"],
            tmp_path)
    assert r.status == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "figs").iterdir())[0] == "fit_loops.png"
    assert json.loads((tmp_path / "p.json").read_text())["model"] == "bouc-wen"
    assert leftovers(tmp_path) == [] and leftovers(tmp_path / "figs") == []


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"bare {name} in --json output")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("policy_from", ["file", "option"])
def test_extrapolation_is_flagged_whatever_set_the_policy(tmp_path, policy_from):
    if policy_from == "file":
        params = write_table_json(tmp_path / "p.json", lambda t: t.update(out_of_range="extrapolate"))
        extra = []
    else:
        params, extra = write_table_json(tmp_path / "p.json"), ["--extrapolate"]
    r = run(["table", params, "--current", "0.5", "--current", "1.04", "--json", *extra], tmp_path)
    assert r.status == 0, r.stderr
    rows = _strict_json(r.stdout)
    assert [row["outside_range"] for row in rows] == [False, True]
    assert rows[1]["out_of_range"] == "extrapolate" and rows[0]["out_of_range"] is None
    text = run(["table", params, "--current", "1.04", *extra], tmp_path).stdout
    assert text.splitlines()[2].endswith("*") and "extrapolated by the current law" in text
    loops = write_loop_csv(tmp_path / "l.csv", scale={"current": 1.04})  # 0, 0.52, 1.04 A
    r = run(["predict", params, loops, "--json", *extra], tmp_path)
    assert r.status == 0, r.stderr
    recs = _strict_json(r.stdout)
    assert [rec["outside_range"] for rec in recs] == [False, False, True]
    assert recs[2]["out_of_range"] == "extrapolate"


def test_clamped_rows_are_flagged_too(tmp_path):
    r = run(["table", write_table_json(tmp_path / "p.json"), "--current", "3", "--clamp", "--json"], tmp_path)
    row = _strict_json(r.stdout)[0]
    assert row["outside_range"] and row["out_of_range"] == "clamp"
    assert row["alpha"] == pytest.approx(159.468)  # the 1 A end value of the seed's Table 1


def test_units_option_conflicting_with_the_header_is_refused(tmp_path):
    r = run(["ceq", write_loop_csv(tmp_path / "l.csv"), "--units", "displacement=deg"], tmp_path)
    assert_one_line_error(r, 2, "l.csv", "angle[rad]", "displacement=deg")


def test_predict_with_general_n_and_beta_equal_minus_gamma(tmp_path):
    """n != 2 with beta = -gamma is admissible: predict gives finite figures (was ZeroDivisionError)."""
    def edit(t):
        for row in t["rows"]:
            row.update(n=3.0, beta=-row["gamma"])
    params = write_table_json(tmp_path / "p.json", edit)
    r = run(["predict", params, write_loop_csv(tmp_path / "l.csv"), "--json"], tmp_path)
    assert r.status == 0, r.stderr
    recs = _strict_json(r.stdout)
    assert len(recs) == 3 and all(0.0 < rec["nrmse"] < 10.0 for rec in recs)
