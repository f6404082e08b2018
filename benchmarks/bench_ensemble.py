"""Speed of ``simulate_ensemble`` (the fit's uncertainty in the closed loop) against a Python loop.

Run: ``python benchmarks/bench_ensemble.py`` (``--samples N``, default 1000).  Fits a
Bouc-Wen table to synthetic seed-like loops (0 and 1 A, noise 5 %), then times, in
this process and after the numba kernels are loaded:

- ``simulate_ensemble(table, "step", "PID+IVD", samples=N)`` (the 5 s step at 10 kHz,
  the seed preset's controller conventions): the draws from the covariance and one
  vectorised sweep over them (target: 1000 samples in under 10 s);
- the baseline: a Python loop of ``simulate`` over the same drawn tables, with traces
  (the default) and with almost none (``record_every`` = the run's length);

and prints the ratios and the largest difference between the two metric sets (they
run the same kernel arithmetic, so it must be ~0).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet
from mrid.models import BoucWen
from mrid.validation import simulate, simulate_ensemble
from mrid.validation.conventions import preset_options
from mrid.validation.scenarios import TABLE_READING_KEYS

#: the seed preset's controller conventions, as ``validate --preset seed`` applies them to a table
OPTIONS = {k: v for k, v in preset_options("seed").items() if k not in TABLE_READING_KEYS}


def fitted_table():
    """A table fitted to 2 cycles of synthetic loops at 0 and 1 A (seed-like parameters, 5 % noise)."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 2.0, 1.0 / 500.0)
    x = math.radians(10.0) * np.sin(2 * np.pi * t)
    records = []
    for k, (current, alpha, c) in enumerate(((0.0, 100.0, 0.103), (1.0, 159.5, 0.322))):
        load = BoucWen(alpha=alpha, c=c, A=4.9999, beta=26882.807, gamma=1.0).torque(t, x)
        load = load + rng.normal(0.0, 0.05 * np.max(np.abs(load)), t.size)
        records.append(LoopRecord(t, x, load, current, test=f"r{k}", frequency=1.0))
    return fit_global(RecordSet(records), n_starts=1).table()


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    args = parser.parse_args()
    n = args.samples
    table = fitted_table()
    simulate_ensemble(table, "step", "PID+IVD", samples=4, seed=0, **OPTIONS)  # load the kernels
    simulate(table, "step", "PID+IVD", **OPTIONS)

    t_ens, ens = timed(lambda: simulate_ensemble(table, "step", "PID+IVD", samples=n, seed=1, **OPTIONS))
    t_draw, draws = timed(lambda: table.sample(n, 1))
    t_loop, loop = timed(lambda: [simulate(d, "step", "PID+IVD", **OPTIONS).metrics for d in draws])
    steps = int(round(5.0 / 1e-4))
    t_bare, _ = timed(lambda: [simulate(d, "step", "PID+IVD", record_every=steps, **OPTIONS) for d in draws])

    ours = ens.samples[["overshoot_deg", "energy_j"]].to_numpy()
    theirs = np.array([[m.overshoot_deg, m.energy_j] for m in loop])
    diff = float(np.max(np.abs(ours - theirs)))
    print(f"{n} samples of the 5 s step (PID+IVD, 10 kHz, seed-preset controller units)")
    print(f"  simulate_ensemble (draws + one sweep)   {t_ens:7.2f} s   target < 10 s: "
          f"{'met' if t_ens < 10.0 else 'NOT met'}")
    print(f"    of which drawing {n} parameter sets    {t_draw:7.2f} s")
    for label, t_base in (("traces", t_loop + t_draw), ("no traces", t_bare + t_draw)):
        print(f"  baseline: loop of simulate, {label:10s}  {t_base:7.2f} s   ratio {t_base / t_ens:5.2f}x")
    print(f"  largest metric difference ensemble vs loop: {diff:.3g}")
    pct = ens.percentiles()
    print(f"  overshoot p05/p50/p95 {pct['overshoot_deg_p05']:.4f} / {pct['overshoot_deg_p50']:.4f} / "
          f"{pct['overshoot_deg_p95']:.4f} deg (nominal {ens.nominal['overshoot_deg']:.4f})")


if __name__ == "__main__":
    main()
