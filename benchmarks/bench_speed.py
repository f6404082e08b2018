"""Speed of the real-device fits and of a first run (issue 12), each against its baseline
measured in the same process.

Run: ``python benchmarks/bench_speed.py [--quick] [--start] [--json OUT.json]`` (full: about
5 minutes on a quiet 2-core machine, most of it the finite-difference Spencer
baseline; ``--quick`` fits 10 of the 30 UTFSM tests, ``--start`` runs figures 5 and 6
only).  ``main(argv=None)`` returns the figures as a dict.  The load average
(``os.getloadavg``) is printed with the figures: on a shared machine wall times scale
with it, CPU times much less.

Figures
    1. Spencer global fit of the UTFSM tests (``--samples-per-cycle 200``, as in the
       README): exact Jacobian (the default, ``solver={"jac": "auto"}``) against finite
       differences (``solver={"jac": "2-point"}``, what mrid did before): wall and CPU
       time, NRMSE, and the relative difference of the two optima's costs.
    2. Spencer global fit of the same tests with the default options (every sample, as
       ``mrid fit mr_damper_utfsm.h5 --model spencer``): the searches on a sketch
       (``Spencer.sketch_samples_per_cycle``, 200 per cycle) at the search tolerance
       (``Spencer.search_options``, 1e-6), polished on every sample, against every search
       on every sample at the reference tolerance (1e-9; what mrid did before): wall and
       CPU time, NRMSE, the relative difference of the costs.
    3. Bouc-Wen global fit of the same tests (default options): wall and CPU time.
    4. One Spencer Jacobian on the full problem: serial (one thread) against parallel
       (a thread per core) record evaluation, and against a finite-difference Jacobian
       (one residual per search coordinate).
    5. ``mrid fit src/mrid/data/seed_gearbox.csv`` as a whole process: cold (empty
       numba cache) against warm (cache filled by the cold run), against the floor of
       any fit (a process importing numpy and scipy.optimize) and the floor of the previous
       path (numpy, scipy.optimize, pandas and numba, which that fit imported).
    6. The Bouc-Wen fits of the seed data and of the UTFSM tests in this process: the
       numpy run-by-run path (records stacked, start grid in one vectorised pass; the
       default) against the stepped numba kernel record by record and point by point
       (what mrid did before), interleaved, with the costs of both optima.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
UTFSM = ROOT / "src" / "mrid" / "data" / "mr_damper_utfsm.h5"
SEED = ROOT / "src" / "mrid" / "data" / "seed_gearbox.csv"


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _cost(result) -> float:
    return float(sum(r.nrmse ** 2 for r in result.records))


def _nrmse(result) -> float:
    return float(np.sqrt(np.mean([r.nrmse ** 2 for r in result.records])))


def bench_fits(records) -> dict:
    from mrid.fitting import fit_global

    out = {}
    fit_global(records[:2], "spencer", samples_per_cycle=200)  # load / compile the kernels
    fit_global(records[:2], "bouc-wen")
    for mode in ("auto", "2-point"):
        res, wall, cpu = _timed(lambda m=mode: fit_global(records, "spencer", samples_per_cycle=200,
                                                         solver={"jac": m}))
        out[f"spencer_{mode}"] = {"wall_s": wall, "cpu_s": cpu, "nrmse": _nrmse(res), "cost": _cost(res)}
    ca, cf = out["spencer_auto"]["cost"], out["spencer_2-point"]["cost"]
    out["spencer_cost_rel_diff"] = abs(ca - cf) / cf
    out.update(bench_sketch(records))
    res, wall, cpu = _timed(lambda: fit_global(records, "bouc-wen"))
    out["bouc_wen"] = {"wall_s": wall, "cpu_s": cpu, "nrmse": _nrmse(res)}
    return out


def bench_sketch(records) -> dict:
    """Spencer on every sample: sketch + search tolerance + polish, against no sketch."""
    from mrid.fitting import fit_global
    from mrid.models import get_model

    cls = get_model("spencer")
    out = {}
    res, wall, cpu = _timed(lambda: fit_global(records, "spencer"))
    out["spencer_full_sketch"] = {"wall_s": wall, "cpu_s": cpu, "nrmse": _nrmse(res), "cost": _cost(res)}
    saved = cls.sketch_samples_per_cycle, cls.search_options
    cls.sketch_samples_per_cycle, cls.search_options = 10 ** 9, {}
    try:
        res, wall, cpu = _timed(lambda: fit_global(records, "spencer"))
    finally:
        cls.sketch_samples_per_cycle, cls.search_options = saved
    out["spencer_full_no_sketch"] = {"wall_s": wall, "cpu_s": cpu, "nrmse": _nrmse(res), "cost": _cost(res)}
    return out


def bench_jacobian(records) -> dict:
    from mrid.fitting.jacobian import ProjectedJacobian
    from mrid.fitting.problem import Layout, VarProProblem, prepare_records
    from mrid.fitting.starts import Coordinates
    from mrid.models import get_model

    prepared, currents = prepare_records(records, samples_per_cycle=200)
    layout = Layout.build(get_model("spencer"), currents.size, None, None)
    problem = VarProProblem(layout, prepared)
    coords = Coordinates(layout, problem.theta_slots, prepared)
    # near the UTFSM optimum (README table): the point the searches spend their time around
    per_current = {"alpha": [4.82e5, 1.21e6, 2.21e6, 3.22e6, 3.98e6],
                   "c0": [1004.0, 2623.0, 5023.0, 6010.0, 7106.0],
                   "c1": [16450.0, 45710.0, 82818.0, 109695.0, 135534.0]}
    shared = {"k0": 1e-3, "x0": -7.9e-4, "beta": -3.89e8, "gamma": 4.037e8}
    index = {float(c): k for k, c in enumerate((0.0, 0.25, 0.5, 0.75, 1.0))}
    u = coords.from_values({(n, g): per_current[n][index[float(currents[g])]] if g is not None
                            else shared[n] for n, g in problem.theta_slots})
    out = {}
    for threads in (1, os.cpu_count() or 1):
        jac = ProjectedJacobian(problem, coords, threads=threads)
        jac(u)
        _, wall, cpu = _timed(lambda j=jac: [j(u) for _ in range(3)])
        out[f"jacobian_threads_{threads}"] = {"wall_s": wall / 3, "cpu_s": cpu / 3}
    _, wall, cpu = _timed(lambda: [problem.residual(coords.to_values(u)) for _ in range(3)])
    out["residual"] = {"wall_s": wall / 3, "cpu_s": cpu / 3}
    out["finite_difference_jacobian_estimate"] = {"wall_s": wall / 3 * len(u), "cpu_s": cpu / 3 * len(u),
                                                  "coordinates": len(u)}
    return out


def _run(cmd, env) -> tuple[float, float]:
    w = time.perf_counter()
    before = os.times()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = os.times()
    return time.perf_counter() - w, (after.children_user - before.children_user
                                     + after.children_system - before.children_system)


def bench_start() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        fit = [sys.executable, "-c", "import sys; from mrid.cli import main; sys.exit(main())",
               "fit", str(SEED)]
        out["cold"] = dict(zip(("wall_s", "cpu_s"), _run(fit, env), strict=True))
        out["warm"] = dict(zip(("wall_s", "cpu_s"), _run(fit, env), strict=True))
        floor = [sys.executable, "-c", "import numpy, scipy.optimize"]
        out["imports_only"] = dict(zip(("wall_s", "cpu_s"), _run(floor, env), strict=True))
        floor = [sys.executable, "-c", "import numpy, scipy.optimize, pandas, numba"]
        out["imports_release1"] = dict(zip(("wall_s", "cpu_s"), _run(floor, env), strict=True))
    return out


def bench_seed_paths(repeats: int = 5, source: Path = SEED) -> dict:
    """A Bouc-Wen fit in process (the seed's, or ``source``'s): run path (records stacked,
    grid vectorised) against the stepped numba kernel record by record and point by point."""
    from mrid.fitting import fit_global
    from mrid.loops import read_loops
    from mrid.models import bouc_wen
    from mrid.models.base import HysteresisModel

    records = read_loops(source)
    cls = bouc_wen.BoucWen
    saved = bouc_wen.z_path_runs, cls.__dict__["design_many"], cls.__dict__["designs_records_together"]

    def stepped(on: bool) -> None:  # None from the run path makes BoucWen use the numba kernel
        bouc_wen.z_path_runs = (lambda *a: None) if on else saved[0]
        cls.design_many = HysteresisModel.__dict__["design_many"] if on else saved[1]
        cls.designs_records_together = HysteresisModel.__dict__["designs_records_together"] if on else saved[2]

    times = {"runs": [], "stepped": []}
    costs = {}
    try:
        for k in range(2 * repeats + 2):
            mode = ("runs", "stepped")[k % 2]
            stepped(mode == "stepped")
            res, wall, _ = _timed(lambda: fit_global(records))
            if k >= 2:  # the first pair loads numba and scipy
                times[mode].append(wall)
            costs[mode] = _cost(res)
    finally:
        stepped(False)
    return {m: {"wall_s": float(np.median(t)), "cost": costs[m]} for m, t in times.items()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 of the 30 UTFSM tests")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--start", action="store_true", help="only the seed fit figures (5 and 6)")
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from mrid.loops import read_loops

    records = list(read_loops(UTFSM))
    if args.quick:
        records = records[::3]
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
          f"{len(records)} UTFSM tests")
    figures = {"load": load, "records": len(records), "start": bench_start()}
    s = figures["start"]
    print(f"mrid fit seed_gearbox.csv  cold {s['cold']['wall_s']:.2f} s wall ({s['cold']['cpu_s']:.2f} s CPU)"
          f"  warm {s['warm']['wall_s']:.2f} s ({s['warm']['cpu_s']:.2f})"
          f"  imports numpy+scipy.optimize {s['imports_only']['wall_s']:.2f} s"
          f"  (+pandas+numba, as before: {s['imports_release1']['wall_s']:.2f} s)"
          f"  cold/warm {s['cold']['wall_s'] / s['warm']['wall_s']:.2f}")
    for key, source, reps in (("seed_paths", SEED, 5), ("utfsm_paths", UTFSM, 3)):
        figures[key] = p = bench_seed_paths(reps, source)
        runs, step = p["runs"], p["stepped"]
        print(f"{source.name} Bouc-Wen fit in process  run path {runs['wall_s']:.3f} s  stepped numba "
              f"kernel {step['wall_s']:.3f} s  (stepped/runs {step['wall_s'] / runs['wall_s']:.2f});"
              f" cost rel. difference {abs(runs['cost'] - step['cost']) / step['cost']:.1e}")
    if args.start:
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=1, default=float))
        return figures
    with threadpool_limits(limits=1, user_api="blas"):
        figures["jacobian"] = j = bench_jacobian(records)
    n = os.cpu_count() or 1
    print(f"Spencer Jacobian ({j['finite_difference_jacobian_estimate']['coordinates']} coordinates): "
          f"serial {j['jacobian_threads_1']['wall_s']:.3f} s  {n} threads "
          f"{j[f'jacobian_threads_{n}']['wall_s']:.3f} s  (serial/parallel "
          f"{j['jacobian_threads_1']['wall_s'] / j[f'jacobian_threads_{n}']['wall_s']:.2f});  "
          f"finite differences ~{j['finite_difference_jacobian_estimate']['wall_s']:.3f} s "
          f"(one residual {j['residual']['wall_s']:.3f} s x coordinates; FD/exact "
          f"{j['finite_difference_jacobian_estimate']['wall_s'] / j[f'jacobian_threads_{n}']['wall_s']:.1f})")
    figures["fits"] = f = bench_fits(records)
    e, d = f["spencer_auto"], f["spencer_2-point"]
    print(f"Spencer fit  exact Jacobian {e['wall_s']:.1f} s wall ({e['cpu_s']:.1f} s CPU), NRMSE "
          f"{100 * e['nrmse']:.3f} %  |  finite differences {d['wall_s']:.1f} s ({d['cpu_s']:.1f}), "
          f"NRMSE {100 * d['nrmse']:.3f} %  |  FD/exact {d['wall_s'] / e['wall_s']:.1f}x; "
          f"optimum cost rel. difference {f['spencer_cost_rel_diff']:.1e}")
    k, n0 = f["spencer_full_sketch"], f["spencer_full_no_sketch"]
    print(f"Spencer fit, every sample (default)  sketch + polish {k['wall_s']:.1f} s wall ({k['cpu_s']:.1f} s CPU), "
          f"NRMSE {100 * k['nrmse']:.3f} %  |  no sketch {n0['wall_s']:.1f} s ({n0['cpu_s']:.1f}), NRMSE "
          f"{100 * n0['nrmse']:.3f} %  |  no sketch / sketch {n0['wall_s'] / k['wall_s']:.1f}x; cost rel. "
          f"difference {(k['cost'] - n0['cost']) / n0['cost']:+.1e}")
    b = f["bouc_wen"]
    print(f"Bouc-Wen fit {b['wall_s']:.2f} s wall ({b['cpu_s']:.2f} s CPU), NRMSE {100 * b['nrmse']:.3f} %")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1, default=float))
    return figures


if __name__ == "__main__":
    main()
