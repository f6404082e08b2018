"""A fork server for the hostile suite: imports mrid once, then runs each case in a fresh fork.

Started by :mod:`hostile_run` as ``python hostile_server.py``.  It reads one JSON request
per line on stdin, ``{"args": [...], "cwd": ..., "timeout": s, "address_space": bytes or
null, "cpu_seconds": s}``, forks, and in the child (its own session, its own limits)
runs ``mrid ARGS`` with stdout/stderr in ``cwd/.mrid_stdout`` / ``.mrid_stderr``.  The
server waits for the child with ``os.wait4`` (its peak memory), kills its process
group after ``timeout`` and answers one JSON line: ``{"status", "seconds", "max_rss",
"timed_out"}``.  Importing numpy, pandas, h5py and mrid once instead of once per case
is what keeps the suite within its minute.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

# one BLAS/OpenMP thread: a fork copies no thread, so none may be running when it forks
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_name] = "1"
os.environ.setdefault("MPLBACKEND", "Agg")

import h5py  # noqa: E402, F401  (imported before the forks: each case starts warm)
import numpy  # noqa: E402, F401
import pandas  # noqa: E402, F401
import scipy.interpolate  # noqa: E402, F401
import scipy.optimize  # noqa: E402, F401

try:  # mrid batch --scheduler imports it: a second per case otherwise
    import distributed  # noqa: E402, F401
except ImportError:  # pragma: no cover
    pass

import mrid.fitting  # noqa: E402, F401
import mrid.loops  # noqa: E402, F401
import mrid.tables  # noqa: E402, F401
from mrid.cli import main  # noqa: E402


def _child(request: dict) -> None:
    """In the fork: limits, files, signals as a fresh process has them, then ``mrid ARGS``."""
    import resource
    import warnings

    os.setsid()
    os.chdir(request["cwd"])
    if request.get("address_space"):
        soft = int(request["address_space"])
        resource.setrlimit(resource.RLIMIT_AS, (soft, soft))
    if request.get("cpu_seconds"):
        cpu = int(request["cpu_seconds"])
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
    for fd, name in ((1, ".mrid_stdout"), (2, ".mrid_stderr")):
        f = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(f, fd)
        os.close(f)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    sys.stdin = open(0, closefd=False)  # noqa: SIM115
    sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", closefd=False)  # noqa: SIM115
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGPIPE):
        signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)
    warnings.resetwarnings()
    warnings.simplefilter("default")
    import logging

    root = logging.getLogger()
    for handler in list(root.handlers):
        root.removeHandler(handler)
    code = 1
    try:
        main(request["args"], prog_name="mrid")
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - as the interpreter would: traceback, status 1
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except Exception:  # noqa: BLE001
            pass
    os._exit(code)


def _serve(request: dict) -> dict:
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        try:
            _child(request)
        finally:
            os._exit(70)
    timed_out = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - t0 > float(request["timeout"]):
            timed_out = True
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            done, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.01)
    return {"status": os.waitstatus_to_exitcode(status), "seconds": time.monotonic() - t0,
            "max_rss": usage.ru_maxrss * 1024, "timed_out": timed_out}


def _warm_up() -> None:
    """Fit, predict and validate a small recording once here, so that every fork starts with
    numba's kernels loaded (loading them costs each fresh process a second or two)."""
    import contextlib
    import io
    import tempfile

    from hostile_files import write_loop_csv

    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()):
        loops = write_loop_csv(Path(d) / "l.csv")
        for args in (["-q", "fit", str(loops), "-o", f"{d}/p.json", "--starts", "1"],
                     ["-q", "predict", f"{d}/p.json", str(loops), "--samples", "2", "--seed", "1"],
                     ["-q", "validate", f"{d}/p.json", "--scenario", "step"], ["-q", "ceq", str(loops)]):
            try:
                main(args, prog_name="mrid")
            except SystemExit:
                pass


def _threads() -> list[str]:
    """Threads besides the main one, by name (jemalloc's purging thread, which Arrow's
    allocator starts at import, is fork-safe: jemalloc handles fork itself)."""
    names = [Path(f"/proc/self/task/{t}/comm").read_text().strip() for t in os.listdir("/proc/self/task")]
    return [n for n in names[1:] if n != "jemalloc_bg_thd"]


if __name__ == "__main__":
    _warm_up()
    assert not _threads(), f"threads {_threads()}: a fork would copy the calling one only"
    out = sys.stdout
    out.write("ready\n")
    out.flush()
    for line in sys.stdin:
        if not line.strip():
            continue
        out.write(json.dumps(_serve(json.loads(line))) + "\n")
        out.flush()
