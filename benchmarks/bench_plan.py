"""Experiment design (issue 26): the speed of ``mrid plan`` and the worth of its tests.

Run: ``python benchmarks/bench_plan.py [--random N] [--skip-design]`` (about a minute).

1. Speed, the seed gearbox (7 currents, Bouc-Wen): ranking 210 candidate sines (5 amplitudes
   x 6 frequencies x 7 currents, budget 3) with :func:`mrid.planning.make_plan` (exact
   Jacobians), in this process after a warm-up, against the straightforward baseline run
   in the same process: each candidate's information from central differences of the
   model's ``torque`` in every free value (2 p simulations per candidate, the reference
   ``tests/planning_reference.brute_force_plan``), the same greedy D-optimal choice; the
   ratio baseline / mrid.  Then ``mrid -q plan`` as a whole
   process (imports and reading included) against the 10 s target.
2. Worth, the synthetic damper of ``tests/planning_reference.py`` fitted from a poor training
   set (2 mm at 1 and 2 Hz, 5 currents): the plan's top 3 tests against ``--random`` random
   3-test picks from the same 120-test grid, every set simulated with noise and refitted:
   the shrinkage of the mean relative standard error of the per-current values and the
   held-out error at 1.5 x the training velocity (8 mm at 0.75 Hz).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 10.0
SEED_H5 = ROOT / "src" / "mrid" / "data" / "seed_gearbox.h5"
GRID = {"amplitude": [0.05, 0.075, 0.1, 0.13, 0.17], "frequency": [0.3, 0.5, 0.8, 1.2, 2.0, 3.0]}


def speed() -> dict[str, float]:
    sys.path.insert(0, str(ROOT / "tests"))
    import mrid
    from mrid.planning import Candidate, make_plan
    from planning_reference import brute_force_plan

    records = mrid.load_seed_gearbox()
    table = mrid.fit_global(records).table()
    candidates = [Candidate(a, f, float(i)) for i in table.currents for a in GRID["amplitude"]
                  for f in GRID["frequency"]]
    make_plan(table, records, candidates=candidates[:7])  # warm-up: numba kernels loaded
    t0 = time.perf_counter()
    plan = make_plan(table, records, candidates=candidates, budget=3)
    t_mrid = time.perf_counter() - t0
    t0 = time.perf_counter()
    picked = [k for k, _ in brute_force_plan(table, records, candidates)]
    t_base = time.perf_counter() - t0
    same = [(candidates[k].amplitude, candidates[k].frequency, candidates[k].current) for k in picked] == \
        [(r["amplitude"], r["frequency"], r["current"]) for r in plan.rows]
    print(f"seed gearbox, {len(candidates)} candidates, budget 3 (in process, after a warm-up)")
    print(f"  baseline (central differences of the torque) {t_base:8.2f} s")
    print(f"  mrid (exact Jacobians)                       {t_mrid:8.2f} s   ratio {t_base / t_mrid:6.1f}x; "
          f"same picks: {same}")
    with tempfile.TemporaryDirectory() as tmp:
        params = Path(tmp) / "seed.json"
        table.write(params)
        spec = ";".join(f"{k}={','.join(map(str, v))}" for k, v in GRID.items())
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "from mrid.cli import main; main()", "-q", "plan", str(params),
                        str(SEED_H5), "--candidates", spec], check=True, capture_output=True, env=env)
        t_cli = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    print(f"  mrid -q plan (whole process)                 {t_cli:8.2f} s   ({cpu:.2f} s CPU) target {TARGET_S:g} s: "
          f"{'met' if t_cli <= TARGET_S else 'MISSED'}")
    return {"mrid_s": t_mrid, "baseline_s": t_base, "cli_s": t_cli}


def design(n_random: int) -> dict[str, float]:
    sys.path.insert(0, str(ROOT / "tests"))
    import planning_reference as damper

    t0 = time.perf_counter()
    out = damper.compare_with_random(n_random=n_random)
    shrink_plan = out["se0"] - out["plan_se"]
    shrink_rand = out["se0"] - float(np.median(out["random_se"]))
    med_held = float(np.median(out["random_held"]))
    print(f"synthetic damper, poor training set (2 mm at 1, 2 Hz; 5 currents); plan vs {n_random} random picks "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"  mean relative SE of the per-current values: training {out['se0']:.4f}, plan {out['plan_se']:.4f}, "
          f"random median {np.median(out['random_se']):.4f}")
    ratio = shrink_plan / shrink_rand
    print(f"  shrinkage: plan {shrink_plan:.4f}, random median {shrink_rand:.4f}: ratio {ratio:.2f} (needed >= 2); "
          f"SE after, random median / plan: {np.median(out['random_se']) / out['plan_se']:.2f}")
    print(f"  held-out NRMSE at 1.5 x the training velocity: training {out['held0']:.4%}, "
          f"plan {out['plan_held']:.4%}, random median {med_held:.4%} (best random {min(out['random_held']):.4%})")
    print(f"  the plan's tests: {', '.join(f'{a * 1e3:g} mm {f:g} Hz {i:g} A' for a, f, i in out['plan'])}")
    return {"shrink_ratio": shrink_plan / shrink_rand, "plan_held": out["plan_held"], "random_held": med_held}


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=20, help="Random 3-test picks (default 20).")
    parser.add_argument("--skip-design", action="store_true", help="Only the speed figures.")
    args = parser.parse_args(argv)
    out = speed()
    if not args.skip_design:
        out.update(design(args.random))
    return out


if __name__ == "__main__":
    main()
