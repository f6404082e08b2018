"""The second hostile pass (issue 21): each reproduction of the issue, in the order it lists them.

Every case runs ``mrid`` forked from the warm server of :mod:`hostile_run` in its own
session, under a wall-clock limit (30 s), a CPU-time limit and an address-space limit
of 1 GiB beyond the warm process, so a hang or a memory bomb fails the test instead of
the machine; each asserts the exit status, the one ``mrid: error:`` line naming the
file or argument, and the peak memory.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hostile_files import write_loop_csv, write_loops_hdf5
from hostile_run import MAX_RSS, SRC, assert_one_line_error, finish, leftovers, run, start

from mrid.exceptions import InputError

LOOPS_HEAD = "time[s],current[A],angle[rad],torque[N*m]"


@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> dict[str, Path]:
    """A fitted table (covariance, envelope) of the small good recording, and its loops."""
    d = tmp_path_factory.mktemp("fitted")
    loops = write_loop_csv(d / "loops.csv")
    r = run(["-q", "fit", loops, "-o", d / "p.json", "--starts", "1"], d)
    assert r.status == 0, r.stderr
    return {"loops": loops, "table": d / "p.json"}


def _edited(fitted: dict[str, Path], path: Path, edit) -> Path:
    table = json.loads(fitted["table"].read_text())
    edit(table)
    path.write_text(json.dumps(table))
    return path


def _finite_json(text: str):
    def refuse(name):
        raise AssertionError(f"bare {name}")
    return json.loads(text, parse_constant=refuse)


# --- 1. the hang: warnings re-emitted into the list they were read from ----------------------------
def test_predict_with_null_envelope_ends_with_finite_figures(fitted, tmp_path):
    def null_velocity_peak(t):
        for row in t["rows"]:
            row["envelope_velocity_peak"] = None
    params = _edited(fitted, tmp_path / "e.json", null_velocity_peak)
    r = run(["predict", params, fitted["loops"], "--json"], tmp_path)
    assert r.status == 0, r.stderr
    assert len(_finite_json(r.stdout)) == 3
    assert "Traceback" not in r.stderr and len(r.lines) <= 3 and r.max_rss < MAX_RSS


@pytest.mark.parametrize("command", ["predict", "validate"])
def test_covariance_not_semidefinite_is_refused_naming_the_table(fitted, tmp_path, command):
    def indefinite(t):
        t["covariance"]["matrix"][0][0] = -1.0
    params = _edited(fitted, tmp_path / "npd.json", indefinite)
    args = [command, params, *([fitted["loops"]] if command == "predict" else ["--scenario", "step"]),
            "--samples", "20"]
    assert_one_line_error(run(args, tmp_path), 2, "npd.json", "positive semidefinite")


def test_other_warnings_are_shown_once_each_not_recorded_again():
    """The context that recorded a warning re-emits it after it closed (it used to loop forever)."""
    import warnings

    from mrid.cli import _one_line_warnings

    class Other(UserWarning):
        pass

    with warnings.catch_warnings(record=True) as outer:
        warnings.simplefilter("always")
        with _one_line_warnings(DeprecationWarning):
            warnings.warn("x", Other, stacklevel=1)
    assert [str(w.message) for w in outer] == ["x"]


# --- 2. a 1 MB HDF5 file declaring 3 x 1.3e8 fill values -------------------------------------------
def test_hdf5_whose_datasets_together_declare_gigabytes_is_refused(tmp_path):
    def fill_value_datasets(f, g):
        for name in ("time", "displacement", "load"):
            del g[name]
            g.create_dataset(name, shape=(130_000_000,), dtype="<f8", chunks=(100_000,), fillvalue=1.0)
    path = write_loops_hdf5(tmp_path / "bomb.h5", fill_value_datasets)
    assert path.stat().st_size < 2**20
    assert_one_line_error(run(["ceq", path], tmp_path), 2, "bomb.h5", "3 datasets declare 390000000 values")


# --- 3. long strings: a 15 MiB one in a table, a 10 MB HDF5 attribute -------------------------------
def test_table_with_a_15_mib_metadata_string_reads_within_memory(fitted, tmp_path):
    params = _edited(fitted, tmp_path / "long.json", lambda t: t["metadata"].update(note="a" * (15 * 2**20 - 40_000)))
    assert params.stat().st_size < 16 * 2**20
    r = run(["table", params, "--current", "0.5", "--json"], tmp_path)
    assert r.status == 0, r.stderr
    assert r.max_rss < 600 * 2**20, f"{r.max_rss / 2**20:.0f} MiB"


def test_hdf5_attribute_of_10_mb_is_refused(tmp_path):
    def long_metadata(f, g):
        g.attrs["metadata"] = json.dumps({"x": "a" * 10_000_000})
    path = write_loops_hdf5(tmp_path / "attr.h5", long_metadata)
    assert_one_line_error(run(["ceq", path], tmp_path), 2, "attr.h5", "metadata", "bytes of text")


def test_json_depth_is_linear_and_skips_strings():
    from mrid.limits import json_depth

    assert json_depth('{"a": [1, [2, "[[[", "\\"[["]]}') == 3
    assert json_depth('["\\\\", [[]]]') == 3  # an escaped backslash does not escape the quote
    assert json_depth('"' + "[" * 10**6 + '"') == 0


# --- 4. batch checksums read only what the fit reads ---------------------------------------------------
def test_batch_checksum_skips_hidden_folders_and_files_not_read(tmp_path):
    from mrid.batch import source_checksum

    dev = tmp_path / "dev"
    (dev / ".cache").mkdir(parents=True)
    write_loop_csv(dev / "run.csv")
    before = source_checksum(dev)
    with open(dev / ".cache" / "big", "wb") as fh:
        fh.truncate(50 * 2**30)  # 50 GB, sparse: hashing it would take minutes
    (dev / "sub").mkdir()
    (dev / "sub" / "x.csv").write_text("not read by the fit\n")
    t0 = time.monotonic()
    assert source_checksum(dev) == before == source_checksum(dev / ".cache" / "..")
    assert time.monotonic() - t0 < 5.0
    write_loop_csv(dev / "run.csv", scale={"torque": 2.0})
    assert source_checksum(dev) != before


@pytest.mark.parametrize("target", ["folder", "parent"])
def test_batch_output_into_the_input_folder_is_refused(tmp_path, target):
    dev = tmp_path / "dev"
    dev.mkdir()
    loops = write_loop_csv(dev / "run.csv")
    device, out = (dev, dev) if target == "folder" else (loops, dev)
    assert_one_line_error(run(["batch", device, "-o", out], tmp_path), 2, "output folder", "dev")
    assert sorted(p.name for p in dev.iterdir()) == ["run.csv"]


# --- 5. the --pattern guard, by construction --------------------------------------------------------
@pytest.mark.parametrize("pattern", [r"((a+))+\.csv", r"(a|a)+\.csv", r"(?P<current>\d+)A.*a.*a.*a.*b",
                                     r"(a?)*x", r"(?:a{1,2}){1,40}x"])
def test_backtracking_patterns_are_refused_before_any_name_is_matched(tmp_path, pattern):
    folder = tmp_path / "rig"
    folder.mkdir()
    (folder / ("a" * 35)).write_text("0 0 0\n")
    r = run(["ceq", folder, "--columns", "time,displacement,torque", "--pattern", pattern], tmp_path, timeout=10)
    assert_one_line_error(r, 2, "rig", "pattern")
    assert r.seconds < 5.0


@pytest.mark.parametrize("pattern", [r"(?P<amplitude>[0-9x]+)mm(?P<frequency>[0-9x]+)Hz(?P<current>[0-9x]+)A\.txt",
                                     r"run-(?P<test>\w)_I(?P<current>[0-9p]+)\.dat",
                                     r"(?P<current>\d+(\.\d+)?)A_(?P<test>.*)\.csv", r"(?:ab){3}"])
def test_the_patterns_rigs_use_pass_the_guard(pattern):
    from mrid.limits import safe_pattern

    assert safe_pattern(pattern, "dir") == pattern


# --- 6. a row with one field too many --------------------------------------------------------------
@pytest.mark.parametrize("comment", [False, True])
def test_row_with_an_extra_field_is_refused_naming_its_line(tmp_path, comment):
    lines = write_loop_csv(tmp_path / "good.csv").read_text().splitlines()
    if comment:  # comment lines send the file to pandas' C engine
        lines.insert(1, "# rig 3")
    k = 500  # 1-based line, below the lines the dialect sniffer looks at
    cells = lines[k - 1].split(",")
    cells[3] = cells[3].replace(".", ",", 1)  # torque written with a decimal comma: 1,5
    lines[k - 1] = ",".join(cells)
    path = tmp_path / "extra.csv"
    path.write_text("\n".join(lines) + "\n")
    for command in ("ceq", "fit"):
        assert_one_line_error(run([command, path], tmp_path), 2, "extra.csv", f"line {k}", "5 fields", "4")


# --- 7. --samples bounded -----------------------------------------------------------------------------
@pytest.mark.parametrize(("command", "samples"), [("validate", "1000000000000000000"), ("predict", "1000000")])
def test_samples_beyond_the_limit_are_refused(fitted, tmp_path, command, samples):
    args = [command, fitted["table"], *([fitted["loops"]] if command == "predict" else []), "--samples", samples]
    r = run(args, tmp_path, timeout=10)
    assert_one_line_error(r, 2, "--samples", "10000")


def test_samples_are_bounded_by_the_memory_of_the_ensemble():
    from mrid.limits import MAX_ENSEMBLE_BYTES, sample_count

    assert sample_count(10, values_per_set=1000) == 10
    with pytest.raises(InputError, match="MiB of predictions"):
        sample_count(10_000, values_per_set=MAX_ENSEMBLE_BYTES // 8 // 5_000)


# --- 8. asteval's symbol table ------------------------------------------------------------------------
@pytest.mark.parametrize("expression", ['open("/etc/passwd").read()', '__import__("os").getcwd()',
                                        "beta.__class__", "[beta][0]", "(lambda: beta)()", '"text"'])
def test_ties_are_arithmetic_only(fitted, tmp_path, expression):
    r = run(["fit", fitted["loops"], "--constrain", f"gamma={expression}"], tmp_path, timeout=10)
    assert_one_line_error(r, 2, "constraint gamma=")
    assert "root:" not in r.stderr


def test_ties_keep_the_listed_math():
    from mrid.fitting.derived import Tie

    tie = Tie.parse("gamma", "0.5*sqrt(beta) + max(beta, 1) - pi*0 + exp(0)", {"beta"})
    assert tie.evaluate({"beta": 4.0}) == pytest.approx(6.0)
    assert np.isnan(Tie.parse("gamma", "beta/0", {"beta"}).evaluate({"beta": 1.0}))


# --- 9. numba's cache optional ----------------------------------------------------------------------
_NO_WRITABLE_FOLDER = """
import os, pathlib, sys, tempfile
def deny(*args, **kwargs):
    raise PermissionError(13, "Permission denied")
tempfile.TemporaryFile = deny                  # numba and mrid probe a folder by writing a file in it
_access = os.access
os.access = lambda p, mode, **k: False if mode & os.W_OK else _access(p, mode, **k)
_exists = pathlib.Path.exists
def exists(self, *args, **kwargs):
    if str(self).startswith("/unreadable"):    # an XDG_CACHE_HOME it may not look into
        raise PermissionError(13, "Permission denied", str(self))
    return _exists(self, *args, **kwargs)
pathlib.Path.exists = exists
os.environ.pop("NUMBA_CACHE_DIR", None)
os.environ["XDG_CACHE_HOME"] = "/unreadable/cache"
from mrid.cli import main
sys.exit(main())
"""


def test_no_writable_cache_folder_is_a_warning_not_a_crash(tmp_path):
    loops = write_loop_csv(tmp_path / "l.csv")
    env = dict(os.environ, PYTHONPATH=SRC, PYTHONWARNINGS="")
    proc = subprocess.run([sys.executable, "-c", _NO_WRITABLE_FOLDER, "ceq", str(loops), "--json"],
                          capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    warning = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(warning) == 1 and "CacheWarning" in warning[0] and "not cached" in warning[0]
    assert len(_finite_json(proc.stdout)) == 3


def test_an_unreadable_parent_is_not_writable(monkeypatch, tmp_path):
    import mrid._numba_cache as nc

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(Path, "exists", refuse)
    assert nc._writable(tmp_path / "numba") is False


# --- 10. tracebacks that became one line ---------------------------------------------------------------
def _two_sample_record(f, g):
    short = f.create_group("r1")
    short.attrs.update(current=0.7, kind="rotary", test="r1")
    for name in ("time", "displacement", "load"):
        short.create_dataset(name, data=g[name][:2])


def _currents_1e_300(t):
    for k, row in enumerate(t["rows"]):
        row["current"] = k * 1e-300


TRACEBACKS = [
    ("displacement-2e-12", lambda d, f: ["fit", write_loop_csv(d / "x.csv", scale={"displacement": 2e-12 / 0.1745})],
     2, ["x.csv", "no admissible beta + gamma"]),
    ("record-of-2-samples-fit", lambda d, f: ["fit", write_loops_hdf5(d / "two.h5", _two_sample_record)],
     2, ["two.h5:/r1", "no full cycle"]),
    ("record-of-2-samples-predict", lambda d, f: ["predict", f["table"], write_loops_hdf5(d / "two.h5",
                                                                                        _two_sample_record)],
     2, ["two.h5:/r1", "no full cycle"]),
    ("tie-gamma-minus-beta", lambda d, f: ["fit", f["loops"], "--constrain", "gamma=-beta", "--starts", "1"],
     1, ["loops.csv", "not finite"]),
    ("seed-negative-predict", lambda d, f: ["predict", f["table"], f["loops"], "--samples", "2", "--seed", "-1"],
     2, ["--seed", "-1"]),
    ("seed-negative-validate", lambda d, f: ["validate", f["table"], "--samples", "2", "--seed", "-1"],
     2, ["--seed", "-1"]),
    ("laws-a-string", lambda d, f: ["table", _edited(f, d / "l.json", lambda t: t.update(laws="x")),
                                    "--current", "0.5"], 2, ["l.json", "laws must be an object"]),
    ("law-a-string", lambda d, f: ["table", _edited(f, d / "l.json", lambda t: t.update(laws={"alpha": "x"})),
                                   "--current", "0.5"], 2, ["l.json", "law of 'alpha'"]),
    ("currents-1e-300-apart", lambda d, f: ["table", _edited(f, d / "c.json", _currents_1e_300), "--current", "0"],
     2, ["c.json", "closer than 1e-09 A"]),
    ("scheduler-tls", lambda d, f: ["batch", f["loops"], "-o", d / "o", "--scheduler", "tls://127.0.0.1:8786"],
     2, ["--scheduler tls://", "tcp://"]),
    ("scheduler-ucx", lambda d, f: ["batch", f["loops"], "-o", d / "o", "--scheduler", "ucx://127.0.0.1:8786"],
     2, ["--scheduler ucx://", "tcp://"]),
]


@pytest.mark.parametrize(("build", "status", "fragments"), [c[1:] for c in TRACEBACKS], ids=[c[0] for c in TRACEBACKS])
def test_former_tracebacks_end_in_one_line(fitted, tmp_path, build, status, fragments):
    r = run(build(tmp_path, fitted), tmp_path)
    assert_one_line_error(r, status, *fragments)
    assert leftovers(tmp_path) == []


def test_a_scheduler_address_that_never_answers_fails_within_its_timeout():
    """A service that accepts and never speaks Dask (a web server waiting for a request)."""
    pytest.importorskip("distributed")
    from mrid.batch import connect

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(4)
    held = []
    stop = threading.Event()

    def accept_and_hold():
        listener.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(listener.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept_and_hold, daemon=True)
    thread.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(InputError, match="no Dask scheduler answers"), \
                connect(f"tcp://127.0.0.1:{listener.getsockname()[1]}", timeout=2.0):
            pass
    finally:
        stop.set()
        thread.join()
        for conn in held:
            conn.close()
        listener.close()
    assert time.monotonic() - t0 < 10.0


# --- 11. the lesser ones -------------------------------------------------------------------------------
def test_sigint_ends_the_run_by_the_signal(fitted, tmp_path):
    """Ctrl-C in a long run (an ensemble of 3000 closed-loop runs): the process ends by SIGINT."""
    t0 = time.monotonic()
    proc = start(["-v", "validate", str(fitted["table"]), "--samples", "3000", "--scenario", "step"], tmp_path)
    log = tmp_path / ".mrid_stderr"
    while "parameter sets" not in log.read_text() and time.monotonic() - t0 < 20:  # inside the ensemble
        assert proc.poll() is None, log.read_text()
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGINT)
    r = finish(proc, tmp_path, t0)
    assert r.status in (-signal.SIGINT, 130), r.stderr  # a shell shows 130 either way
    assert "mrid: interrupted" in r.stderr
    assert "Aborted" not in r.stderr and "Traceback" not in r.stderr
    assert leftovers(tmp_path) == []


def _many_rows(path: Path, rows: int) -> Path:
    block = "".join(f"{k * 1e-3:.3f},0.5,{0.17 * np.sin(2 * np.pi * k * 1e-3):.6f},{1.5 if k % 1000 < 500 else -1.5}\n"
                    for k in range(1000))
    with open(path, "w") as fh:
        fh.write(LOOPS_HEAD + "\n")
        fh.write(block * (rows // 1000))  # time repeats: the file is refused, but only after it is parsed
    return path


def test_a_csv_larger_than_the_memory_limit_is_refused_before_parsing(tmp_path):
    path = _many_rows(tmp_path / "big.csv", 400_000)
    r = run(["ceq", path], tmp_path, address_space=32 * 2**20)  # 1.6 million cells need ~38 MB
    assert_one_line_error(r, 1, "big.csv", "needs about", "MiB")


def test_a_csv_under_an_address_space_limit_is_read_without_arrow(tmp_path):
    """Arrow aborts (SIGABRT) when a ulimit -v denies its reservations; the C engine reads."""
    path = _many_rows(tmp_path / "big.csv", 400_000)
    r = run(["ceq", path], tmp_path, address_space=600 * 2**20)
    assert r.status in (1, 2), r.stderr  # never -6
    assert_one_line_error(r, r.status, "big.csv")


def _hdf5_attr(name, value, on="group"):
    def mutate(f, g):
        {"group": g, "file": f, "dataset": g["time"]}[on].attrs[name] = value
    return mutate


LESSER = [
    ("hdf5-kind-not-utf8", lambda d: ["ceq", write_loops_hdf5(d / "k.h5", _hdf5_attr("kind", np.bytes_(b"caf\xe9"),
                                                                                   "file"))], 2, ["k.h5", "UTF-8"]),
    ("hdf5-units-not-utf8", lambda d: ["ceq", write_loops_hdf5(d / "u.h5", _hdf5_attr("units", np.bytes_(b"\xe9"),
                                                                                    "dataset"))],
     2, ["u.h5:/r0/time@units", "UTF-8"]),
    ("hdf5-truncated", lambda d: ["ceq", _truncated(write_loops_hdf5(d / "t.h5", lambda f, g: None))], 2, ["t.h5"]),
    ("path-too-long", lambda d: ["ceq", "a" * 5000], 2, ["5000 characters", "too long"]),
    ("output-path-too-long", lambda d: ["fit", write_loop_csv(d / "l.csv"), "-o", "a" * 5000 + ".json"],
     2, ["characters", "too long"]),
    ("empty-unit", lambda d: ["ceq", _replace(write_loop_csv(d / "l.csv"), "time[s]", "time[]")],
     2, ["l.csv", "time[]", "empty unit"]),
    ("units-force-on-torque", lambda d: ["ceq", write_loop_csv(d / "l.csv"), "--units", "force=rad"],
     2, ["l.csv", "force=rad", "torque"]),
    ("units-wrong-dimension", lambda d: ["ceq", write_loop_csv(d / "l.csv"), "--units", "velocity=N"],
     2, ["l.csv", "velocity=N"]),
    ("frequency-1e300", lambda d: ["ceq", write_loops_hdf5(d / "f.h5", _hdf5_attr("frequency", 1e300))],
     2, ["f.h5", "Nyquist"]),
    ("empty-path-ceq", lambda d: ["ceq", ""], 2, ["''", "empty path"]),
    ("empty-path-table", lambda d: ["table", "", "--current", "0.5"], 2, ["''", "empty path"]),
    ("empty-path-batch", lambda d: ["batch", "", "-o", d / "o"], 2, ["''", "empty path"]),
]


def _truncated(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _replace(path: Path, old: str, new: str) -> Path:
    path.write_text(path.read_text().replace(old, new, 1))
    return path


@pytest.mark.parametrize(("build", "status", "fragments"), [c[1:] for c in LESSER], ids=[c[0] for c in LESSER])
def test_lesser_inputs_fail_in_one_line_naming_the_file(tmp_path, build, status, fragments):
    assert_one_line_error(run(build(tmp_path), tmp_path), status, *fragments)


def test_a_double_bom_keeps_the_test_column(tmp_path):
    path = write_loop_csv(tmp_path / "b.csv", test="run")
    path.write_bytes(b"\xef\xbb\xbf\xef\xbb\xbf" + path.read_bytes())
    r = run(["ceq", path, "--json"], tmp_path)
    assert r.status == 0, r.stderr
    assert sorted(rec["test"] for rec in _finite_json(r.stdout)) == ["run0", "run0.5", "run1"]


def test_a_damaged_hdf5_chunk_names_the_file(tmp_path):
    from mrid.loops import read_loops
    from mrid.loops.hdf5_io import write_hdf5

    path = tmp_path / "gz.h5"
    write_hdf5(read_loops(write_loop_csv(tmp_path / "l.csv")), path, compression="gzip")
    data = bytearray(path.read_bytes())
    for k in range(len(data) // 2, len(data) // 2 + 64):
        data[k] ^= 0xFF
    path.write_bytes(bytes(data))
    r = run(["ceq", path], tmp_path)
    assert r.status in (0, 2), r.stderr  # the bytes hit data or a header: a result, or a refusal
    if r.status == 2:
        assert_one_line_error(r, 2, "gz.h5")


def test_spreadsheet_cells_are_guarded_and_numbers_stay_numbers(tmp_path):
    import pandas as pd

    from mrid.csvsafe import guard_cell
    from mrid.fleet import read_summary, write_summary

    assert [guard_cell(c) for c in ("=cmd|calc", "+1+2", "-2+3", "@SUM(A1)", "\tx", "-1.5", "+3e-2", "ok", 1.5)] == \
        ["'=cmd|calc", "'+1+2", "'-2+3", "'@SUM(A1)", "'\tx", "-1.5", "+3e-2", "ok", 1.5]
    summary = pd.DataFrame({"device": ["=cmd|calc", "-1.5", "ok"], "status": ["ok"] * 3, "error": ["", "", "@x"],
                            "nrmse[-]": [-1.5, 0.1, 0.2], "outlier": [False] * 3, "outlier_in": [""] * 3})
    write_summary(summary, tmp_path / "summary.csv")
    text = (tmp_path / "summary.csv").read_text()
    assert "\n'=cmd|calc,ok,,-1.5," in text and "\n-1.5,ok," in text and ",'@x," in text
    back = read_summary(tmp_path / "summary.csv")
    assert list(back["device"].astype(str)) == ["=cmd|calc", "-1.5", "ok"] and back["error"][2] == "@x"


def test_beta_plus_gamma_zero_is_one_rule_for_table_predict_and_validate(fitted, tmp_path):
    def on_the_edge(t):
        for row in t["rows"]:
            row["beta"] = -row["gamma"]
        t["covariance"] = None
    params = _edited(fitted, tmp_path / "edge.json", on_the_edge)
    for args in (["table", params, "--current", "0.5", "--json"], ["predict", params, fitted["loops"], "--json"],
                 ["validate", params, "--scenario", "step", "--json"]):
        r = run(args, tmp_path)
        assert r.status == 0, (args[0], r.stderr)
        assert _finite_json(r.stdout)

    def below_the_edge(t):
        on_the_edge(t)
        for row in t["rows"]:
            row["beta"] -= 1.0
    params = _edited(fitted, tmp_path / "below.json", below_the_edge)
    for args in (["table", params, "--current", "0.5"], ["predict", params, fitted["loops"]],
                 ["validate", params, "--scenario", "step"]):
        assert_one_line_error(run(args, tmp_path), 2, "below.json", "beta + gamma")
