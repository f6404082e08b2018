"""Issue 25's figures, each next to its reference measured in the same run.

Run: ``python benchmarks/bench_targets.py [--quick] [--json OUT]`` (``--quick``: one round
of each pair of fits and two of the processes, about 3 minutes on a quiet 2-core
machine, most of it the references; without it two rounds, alternating, best of each).  On a shared
machine wall times grow with the load, so every figure is printed with its reference,
measured interleaved in this process (or, for whole processes, in alternating
subprocesses), and the load average (``os.getloadavg``) is printed with them.

Figures (target in brackets):

1. ``import mrid`` as a whole process, against ``python -c pass`` [0.25 s].
2. ``mrid fit src/mrid/data/seed_gearbox.csv`` as a whole process, warm and with an empty
   numba cache, against a process importing numpy and scipy.optimize (what any fit
   needs) [warm 1.0 s, cold 3 s].  Python's bytecode cache is on (a user's install has
   one; this machine's ``PYTHONDONTWRITEBYTECODE=1`` would recompile mrid every run).
3. The default Spencer fit of the 30 UTFSM tests in process [5 s wall], against the same
   fit as mrid made it before issue 25 (the polish by the trust-region search, after a
   sketch only, and every cycle of each test in the sketch): wall, CPU, the relative
   difference of the reported costs [the same optimum: equal to 1e-8].
4. The Bouc-Wen fit of the same tests [1.5 s], against the numpy n = 2 path forced.
5. Spencer [10 s] and Bouc-Wen [3 s] on the synthetic 100 Hz lab set
   (``benchmarks/lab100hz.py``), against the same references.

Not here: ``mrid cv`` with Spencer (minutes: ``benchmarks/bench_crossval.py``), the batch
of 13 devices (``benchmarks/bench_batch.py --only fleet``), the 1e6-sample torque against
the reference compiled kernel (``benchmarks/bench_models.py --quick``); ``run_all.py
--quick`` runs all of them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
UTFSM = ROOT / "src" / "mrid" / "data" / "mr_damper_utfsm.h5"
SEED = ROOT / "src" / "mrid" / "data" / "seed_gearbox.csv"
sys.path.insert(0, str(HERE))


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


def _run(cmd: list[str], env: dict) -> tuple[float, float]:
    w = time.perf_counter()
    before = os.times()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = os.times()
    return time.perf_counter() - w, (after.children_user - before.children_user
                                     + after.children_system - before.children_system)


def bench_processes(rounds: int) -> dict:
    """Figures 1 and 2: whole processes, alternating, median of ``rounds``."""
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pyc")
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        fit = [sys.executable, "-c", "import sys; from mrid.cli import main; sys.exit(main())", "fit", str(SEED),
               "-o", str(Path(tmp) / "p.json")]
        cmds = {"pass": [sys.executable, "-c", "pass"], "import mrid": [sys.executable, "-c", "import mrid"],
                "numpy+scipy.optimize": [sys.executable, "-c", "import numpy, scipy.optimize"], "fit warm": fit}
        for cmd in cmds.values():  # fill the bytecode cache
            _run(cmd, env)
        times: dict = {k: [] for k in (*cmds, "fit cold")}
        for k in range(rounds):
            for name, cmd in cmds.items():
                times[name].append(_run(cmd, env))
            cold = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / f"numba{k}")}
            times["fit cold"].append(_run(fit, cold))
        for name, t in times.items():
            out[name] = {"wall_s": statistics.median(w for w, _ in t), "cpu_s": statistics.median(c for _, c in t)}
    p = out
    print(f"import mrid: {p['import mrid']['wall_s']:.3f} s wall, python -c pass {p['pass']['wall_s']:.3f} s: "
          f"import alone {p['import mrid']['wall_s'] - p['pass']['wall_s']:.3f} s (target 0.25 s); {_load()}")
    print(f"mrid fit seed_gearbox.csv: warm {p['fit warm']['wall_s']:.2f} s wall ({p['fit warm']['cpu_s']:.2f} s CPU),"
          f" cold {p['fit cold']['wall_s']:.2f} s; reference: numpy + scipy.optimize imports "
          f"{p['numpy+scipy.optimize']['wall_s']:.2f} s ({p['numpy+scipy.optimize']['cpu_s']:.2f} s CPU): "
          f"warm / imports {p['fit warm']['wall_s'] / p['numpy+scipy.optimize']['wall_s']:.2f} "
          f"(targets warm 1.0 s, cold 3 s); {_load()}")
    return out


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _cost(res) -> float:
    return float(sum(r.nrmse ** 2 for r in res.records))


#: mrid before issue 25: the trust-region polish, after a sketch only, and every cycle in the sketch
REFERENCE_SPENCER = "trust-region polish, every cycle in the sketch"


def _fit_pair(records, model: str, reference: str, rounds: int) -> dict:
    """The default fit and its reference, interleaved (reference first, then alternating); best of ``rounds``."""
    from mrid.fitting import fit as fit_module
    from mrid.fitting import fit_global
    from mrid.models import bouc_wen

    out: dict = {}
    cycles = fit_module.SKETCH_CYCLES
    order = [("reference", "mrid"), ("mrid", "reference")]
    for k in range(rounds):
        for mode in order[k % 2]:
            if mode == "reference" and reference == REFERENCE_SPENCER:
                fit_module.GAUSS_NEWTON_POLISH, fit_module.SKETCH_CYCLES = False, None
            if mode == "reference" and reference == "numpy path":
                bouc_wen.N2_PATH = "numpy"
            try:
                res, wall, cpu = _timed(lambda: fit_global(records, model))
            finally:
                fit_module.GAUSS_NEWTON_POLISH, fit_module.SKETCH_CYCLES = True, cycles
                bouc_wen.N2_PATH = "auto"
            if mode not in out or wall < out[mode]["wall_s"]:
                out[mode] = {"wall_s": wall, "cpu_s": cpu, "cost": _cost(res), "load": os.getloadavg()[0]}
    out["cost_rel_diff"] = (out["mrid"]["cost"] - out["reference"]["cost"]) / out["reference"]["cost"]
    return out


def _print_pair(label: str, target: float, reference: str, p: dict) -> None:
    m, r = p["mrid"], p["reference"]
    print(f"{label}: {m['wall_s']:.2f} s wall ({m['cpu_s']:.2f} s CPU, target {target:g} s); reference "
          f"({reference}) {r['wall_s']:.2f} s ({r['cpu_s']:.2f} s CPU): mrid/reference wall "
          f"{m['wall_s'] / r['wall_s']:.2f}, CPU {m['cpu_s'] / r['cpu_s']:.2f}; cost {m['cost']:.10g}, "
          f"{p['cost_rel_diff']:+.1e} relative to the reference's; load {r['load']:.2f}, {m['load']:.2f}")


def bench_fits(rounds: int) -> dict:
    """Figures 3-5, after a warm-up fit of each model (kernels loaded)."""
    from lab100hz import make_lab100hz

    from mrid.fitting import fit_global
    from mrid.loops import read_loops

    utfsm = list(read_loops(UTFSM))
    lab = list(make_lab100hz())
    fit_global(utfsm[:2], "spencer")
    fit_global(utfsm[:2], "bouc-wen")
    out = {}
    sets = (("utfsm", utfsm, "30 UTFSM tests", 5.0, 1.5), ("lab", lab, "38 synthetic 100 Hz tests", 10.0, 3.0))
    for key, records, label, t_spencer, t_bw in sets:
        for model, target, reference in (("spencer", t_spencer, REFERENCE_SPENCER),
                                         ("bouc-wen", t_bw, "numpy path")):
            out[f"{key}_{model}"] = p = _fit_pair(records, model, reference, rounds)
            _print_pair(f"{model} fit, {label}", target, reference, p)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one round of each fit pair, 2 process rounds")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--only", choices=["processes", "fits"], action="append")
    args = ap.parse_args(argv)
    only = set(args.only or ["processes", "fits"])
    print(f"{os.cpu_count()} cores; {_load()}")
    figures: dict = {}
    if "processes" in only:
        figures["processes"] = bench_processes(2 if args.quick else 5)
    if "fits" in only:
        figures["fits"] = bench_fits(1 if args.quick else 2)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    return figures


if __name__ == "__main__":
    main()
