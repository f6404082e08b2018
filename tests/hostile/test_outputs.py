"""Outputs under hostile conditions: signals, killed runs, failures after the fit (issue 15)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest
from hostile_files import write_loop_csv, write_table_json
from hostile_run import SRC, leftovers, run

from mrid._atomic import remove_stale, write_text_atomic

_WRITER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import numpy as np
    from mrid._atomic import atomic_path
    target = Path(sys.argv[1])
    with atomic_path(target) as tmp:
        if target.suffix == ".h5":
            import h5py
            with h5py.File(tmp, "w") as f:
                f.create_dataset("x", data=np.arange(1000.0))
                f.flush()
                os.kill(os.getpid(), signal.SIGTERM)
        else:
            tmp.write_text("half a tab")
            os.kill(os.getpid(), signal.SIGTERM)
    print("not reached")
""")


@pytest.mark.parametrize("name", ["out.json", "out.h5"])
def test_sigterm_in_the_write_window_removes_the_temporary(tmp_path, name):
    target = tmp_path / name
    target.write_text("old")
    proc = subprocess.run([sys.executable, "-c", _WRITER, str(target)], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=SRC), timeout=60)
    assert proc.returncode == -signal.SIGTERM, proc.stderr
    assert "not reached" not in proc.stdout
    assert leftovers(tmp_path) == []
    assert target.read_text() == "old"


def test_sigterm_during_a_run_leaves_no_temporary(tmp_path):
    """SIGTERM at several moments of a ceq run writing a table and a figure: no temporary survives."""
    import time

    from hostile_run import finish, start

    loops = write_loop_csv(tmp_path / "l.csv")
    for delay in (0.3, 0.6, 0.9, 1.2):
        t0 = time.monotonic()
        proc = start(["ceq", str(loops), "-o", str(tmp_path / "t.h5"), "--plot", str(tmp_path / "f.png")],
                     tmp_path)
        time.sleep(delay)
        # os.kill, not proc.send_signal: that polls first and may reap a run that has
        # just finished, which finish() (os.wait4) must do itself
        os.kill(proc.pid, signal.SIGTERM)
        r = finish(proc, tmp_path, t0)
        assert r.status in (0, -signal.SIGTERM), r.stderr
        assert leftovers(tmp_path) == [], delay


def test_stale_temporaries_of_dead_runs_are_removed_by_the_next_write(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    target = tmp_path / "p.json"
    stale = tmp_path / f".p.json.{dead.pid}.x1y2.tmp"
    live = tmp_path / f".p.json.{os.getppid()}.x1y2.tmp"  # a running process (pytest's parent)
    other = tmp_path / f".q.json.{dead.pid}.x1y2.tmp"  # another target's: not ours to remove
    for p in (stale, live, other):
        p.write_text("partial")
    write_text_atomic(target, "{}")
    assert target.read_text() == "{}"
    assert not stale.exists() and live.exists() and other.exists()
    assert remove_stale(tmp_path / "q.json") == [other]


def test_failed_run_after_the_fit_leaves_the_old_table(tmp_path):
    """A figure that cannot be written fails the run (exit 1) and the table is not replaced."""
    loops = write_loop_csv(tmp_path / "l.csv")
    old = write_table_json(tmp_path / "p.json").read_text()
    figs = tmp_path / "figs"
    (figs / "fit_parameters.png").mkdir(parents=True)  # a folder where a figure goes
    r = run(["-q", "fit", loops, "-o", tmp_path / "p.json", "--figures", figs], tmp_path)
    assert r.status == 1 and len(r.lines) == 1 and r.lines[0].startswith("mrid: error: "), r.stderr
    assert "fit_parameters.png" in r.lines[0]
    assert (tmp_path / "p.json").read_text() == old
    assert leftovers(tmp_path) == [] and leftovers(figs) == []
