"""Run ``mrid`` in a subprocess under a wall-clock limit and measure its peak memory.

:func:`run` forks each case from one warm server process (:mod:`hostile_server`: mrid
and its dependencies imported once), in its own session, with its own resource limits
(``address_space`` for memory bombs, ``cpu_seconds`` and the wall-clock ``timeout``
for hangs); :func:`run_fresh` starts a new interpreter, for what happens at import or
to a real process (signals).
"""

from __future__ import annotations

import atexit
import json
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


def run_fresh(args: list[str], cwd: Path, timeout: float = WALL_S) -> Run:
    """``mrid ARGS`` in a new interpreter in ``cwd``, to completion within ``timeout`` seconds."""
    t0 = time.monotonic()
    return finish(start([str(a) for a in args], cwd), cwd, t0, timeout)


#: address space a case may add to the warm server's (a bomb fails past it) [bytes]
BOMB_BUDGET = 2**30

_server: subprocess.Popen | None = None


def _fork_server() -> subprocess.Popen:
    """The warm fork server, started on first use and ended with the test session."""
    global _server
    if _server is None or _server.poll() is not None:
        env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
                   MPLBACKEND="Agg", PYTHONWARNINGS="")
        _server = subprocess.Popen([sys.executable, str(Path(__file__).with_name("hostile_server.py"))],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        assert _server.stdout.readline().strip() == "ready"
        atexit.register(_server.kill)
    return _server


def _vm_size(pid: int) -> int:
    """Virtual memory size of process ``pid`` [bytes]."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(status.split("VmSize:")[1].split()[0]) * 1024


def run(args: list[str], cwd: Path, timeout: float = WALL_S, *, address_space: int | None = None,
        cpu_seconds: int | None = None) -> Run:
    """``mrid ARGS`` in ``cwd``, forked from the warm server, to completion within ``timeout`` s.

    ``address_space``: the case's RLIMIT_AS, bytes beyond the server's own address space
    (default :data:`BOMB_BUDGET`; 0 for none); ``cpu_seconds``: its RLIMIT_CPU.
    """
    server = _fork_server()
    budget = BOMB_BUDGET if address_space is None else address_space
    request = {"args": [str(a) for a in args], "cwd": str(cwd), "timeout": timeout,
               "address_space": _vm_size(server.pid) + budget if budget else None,
               "cpu_seconds": cpu_seconds or int(timeout) + 5}
    server.stdin.write(json.dumps(request) + "\n")
    server.stdin.flush()
    answer = json.loads(server.stdout.readline())
    stdout = (cwd / ".mrid_stdout").read_text(errors="replace")
    stderr = (cwd / ".mrid_stderr").read_text(errors="replace")
    (cwd / ".mrid_stdout").unlink()
    (cwd / ".mrid_stderr").unlink()
    if answer["timed_out"]:
        raise AssertionError(f"mrid {request['args']} still running after {timeout} s (hang)")
    return Run(answer["status"], stdout, stderr, answer["seconds"], answer["max_rss"])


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
