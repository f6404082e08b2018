"""Run ``mrid`` in a subprocess under a wall-clock limit and measure its peak memory."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mrid

SRC = str(Path(mrid.__file__).resolve().parents[1])
#: every hostile case must end within this [s] (the issue's bound is 30 s; small fixtures)
WALL_S = 30.0
#: and stay under this peak resident memory [bytes]
MAX_RSS = 2**30


@dataclass
class Run:
    status: int
    stdout: str
    stderr: str
    seconds: float
    max_rss: int  # peak resident set size [bytes]

    @property
    def lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.strip()]


def start(args: list[str], cwd: Path, stdin=subprocess.DEVNULL) -> subprocess.Popen:
    """Start ``mrid ARGS`` with this checkout's sources, output into files in ``cwd``."""
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg", PYTHONWARNINGS="")
    code = "import sys; from mrid.cli import main; sys.exit(main())"
    out = open(cwd / ".mrid_stdout", "w")  # noqa: SIM115 (closed by the caller through the file)
    err = open(cwd / ".mrid_stderr", "w")  # noqa: SIM115
    proc = subprocess.Popen([sys.executable, "-c", code, *args], cwd=cwd, env=env, stdin=stdin,
                            stdout=out, stderr=err, start_new_session=True)
    out.close()
    err.close()
    return proc


def finish(proc: subprocess.Popen, cwd: Path, t0: float, timeout: float = WALL_S) -> Run:
    """Wait for ``proc`` with ``os.wait4`` (peak memory of this child); kill it after ``timeout``."""
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() - t0 > timeout:
            os.killpg(proc.pid, signal.SIGKILL)
            os.wait4(proc.pid, 0)
            raise AssertionError(f"mrid {proc.args[3:]} still running after {timeout} s (hang)")
        time.sleep(0.02)
    proc.returncode = os.waitstatus_to_exitcode(status)
    seconds = time.monotonic() - t0
    stdout = (cwd / ".mrid_stdout").read_text(errors="replace")
    stderr = (cwd / ".mrid_stderr").read_text(errors="replace")
    (cwd / ".mrid_stdout").unlink()
    (cwd / ".mrid_stderr").unlink()
    return Run(proc.returncode, stdout, stderr, seconds, usage.ru_maxrss * 1024)


def run(args: list[str], cwd: Path, timeout: float = WALL_S) -> Run:
    """``mrid ARGS`` in ``cwd``, to completion within ``timeout`` seconds."""
    t0 = time.monotonic()
    return finish(start([str(a) for a in args], cwd), cwd, t0, timeout)


def assert_one_line_error(r: Run, status: int, *fragments: str) -> None:
    """Exit ``status``, exactly one stderr line ``mrid: error: ...`` holding ``fragments``, bounded."""
    assert "Traceback" not in r.stderr, r.stderr
    assert r.status == status, (r.status, r.stderr)
    assert len(r.lines) == 1, r.stderr
    assert r.lines[0].startswith("mrid: error: "), r.stderr
    for f in fragments:
        assert f in r.lines[0], (f, r.lines[0])
    assert r.max_rss < MAX_RSS, f"peak memory {r.max_rss / 2**20:.0f} MiB"


def leftovers(folder: Path) -> list[str]:
    """Temporary files mrid may have left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
