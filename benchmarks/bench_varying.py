"""Varying-command benchmark (issue 20): Spencer et al. (1997)'s identification, end to end.

Run: ``python benchmarks/bench_varying.py [--quick] [--json OUT.json]``
(full: one 60 000-sample fit, a few minutes on a loaded 2-core machine; ``--quick``: 15 000).

Data
    Spencer et al.'s published damper (``mrid.models.SPENCER_1997_SI``, eta = 190 1/s)
    driven by band-limited random displacement (0-20 Hz, RMS 4 mm, peaks about +-1 cm)
    and a random switching voltage (a uniform level in 0-2.25 V every 5-50 ms) through the
    first-order filter, sampled at 3 kHz, made by mrid's device (checked against scipy's
    Radau on the continuous equations in ``tests/fitting/test_varying_command.py``), with
    Gaussian noise of 1 % of the force's RMS (numpy seeds 5 train, 11 unseen).

Figures
    * the fit (``mrid.fitting.fit_global(records, "spencer")``, defaults) wall time against
      the 30 s target, and its NRMSE against the noise floor;
    * every gauge-free parameter against the truth: the law coefficients (alpha in the
      A = 1 gauge, i.e. alpha*A), beta*A, gamma*A, k0, k1, x0, k1*x0 and eta, relative error;
    * an unseen random record predicted by the fitted table against the published model
      (RMSE ratio, target <= 1.05);
    * ``table.simulate`` of 1e6 samples with a varying command and the filter (target
      <= 50 ms), against a plain compiled loop of the same step in the same process.

``main(argv=None)`` returns every figure as a dict.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "fitting"))

from spencer1997_synthetic import FS, V_MAX, random_displacement, switching_command  # noqa: E402

from mrid.envelope import EnvelopeWarning  # noqa: E402
from mrid.fitting import fit_global, predict  # noqa: E402
from mrid.loops import LoopRecord  # noqa: E402
from mrid.models import SPENCER_1997_SI, spencer_1997_params  # noqa: E402
from mrid.tables import ParameterTable  # noqa: E402


def published() -> ParameterTable:
    u = np.array([0.0, V_MAX])
    rows = [spencer_1997_params(v) for v in u]
    values = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return ParameterTable("spencer", u, values, kind="linear", method="linear",
                          command_filter={"eta": SPENCER_1997_SI["eta"]})


def record(n: int, seed: int) -> tuple[LoopRecord, float]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    x, cmd = random_displacement(n, rng), switching_command(n, rng)
    f = published().simulate(t, x, cmd, envelope=False)
    sigma = 0.01 * float(np.std(f))
    return LoopRecord(time=t, displacement=x, load=f + sigma * rng.standard_normal(n), current=float(np.median(cmd)),
                      kind="linear", test=f"random{seed}", current_trace=cmd, varying_command=True), sigma


def truths() -> dict[str, float]:
    p, A = SPENCER_1997_SI, SPENCER_1997_SI["A"]
    return {"alpha_I0": p["alpha_a"] * A, "alpha_I1": p["alpha_b"] * A, "c0_I0": p["c0a"], "c0_I1": p["c0b"],
            "c1_I0": p["c1a"], "c1_I1": p["c1b"], "beta": p["beta"] * A, "gamma": p["gamma"] * A, "k0": p["k0"],
            "k1": p["k1"], "x0": p["x0"], "k1*x0": p["k1"] * p["x0"], "eta": p["eta"]}


def simulate_speed(n: int = 1_000_000) -> dict[str, float]:
    from mrid.models import _stepping

    rng = np.random.default_rng(0)
    t = np.arange(n) / FS
    x = 0.01 * np.sin(2 * np.pi * 5.0 * t)
    v = 0.01 * 2 * np.pi * 5.0 * np.cos(2 * np.pi * 5.0 * t)
    cmd = np.repeat(rng.uniform(0, V_MAX, n // 60 + 1), 60)[:n]
    bw = ParameterTable("bouc-wen", [0.0, V_MAX], {"alpha": [100.0, 400.0], "c": [1.0, 3.0], "A": [1.0, 1.0],
                                                   "beta": [1e4, 1e4], "gamma": [1e3, 1e3], "n": [2.0, 2.0],
                                                   "f0": [0.0, 0.0]}, kind="linear", method="linear",
                        command_filter={"eta": 190.0})
    bw.simulate(t[:100], x[:100], cmd[:100], velocity=v[:100], envelope=False)  # load the compiled code
    best = np.inf
    for _ in range(5):
        s = time.perf_counter()
        bw.simulate(t, x, cmd, velocity=v, envelope=False)
        best = min(best, time.perf_counter() - s)
    # reference: the bare loop of the model's step with parameters held (no filter, no laws)
    step = bw.model_class.step_kernel()
    p = np.array([100.0, 1.0, 1.0, 1e4, 1e3, 2.0, 0.0])
    out = np.empty(n)
    ref = np.inf
    for _ in range(5):
        s = time.perf_counter()
        _stepping.run_rows_into(out, step, np.zeros(1), p[None, :], p[None, :], t, x, v, float(x[0]))
        ref = min(ref, time.perf_counter() - s)
    return {"simulate_1e6_s": best, "reference_loop_1e6_s": ref, "ratio": best / ref}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="15 000 samples instead of 60 000")
    ap.add_argument("--json", metavar="OUT")
    args = ap.parse_args(argv)
    n = 15_000 if args.quick else 60_000
    train, sigma = record(n, 5)
    fit_global([record(3000, 1)[0]], "spencer")  # compile and load once (not timed)
    start = time.perf_counter()
    result = fit_global([train], "spencer")
    elapsed = time.perf_counter() - start
    coef = {k: v for law in result.laws.values() for k, v in law["coefficients"].items()}
    got = {**coef, **{k: float(result.values[k][0]) for k in ("beta", "gamma", "k0", "k1", "x0")},
           "eta": result.options["eta"]}
    got["k1*x0"] = got["k1"] * got["x0"]
    errors = {k: got[k] / v - 1.0 for k, v in truths().items()}
    unseen, _ = record(6000, 11)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        fitted = predict(result.table(), [unseen]).records[0].rmse
        truth = predict(published(), [unseen]).records[0].rmse
    speed = simulate_speed()
    figures = {"samples": n, "fit_s": elapsed, "fit_target_s": 30.0, "nrmse": result.nrmse,
               "noise_floor_nrmse": sigma / float(np.ptp(train.load)), "evaluations": result.n_evaluations,
               "relative_errors": errors, "unseen_rmse_ratio": fitted / truth, **speed,
               "load": os.getloadavg()[0]}
    print(f"varying-command Spencer fit, {n} samples at 3 kHz: {elapsed:.2f} s (target 30 s), "
          f"{result.n_evaluations} evaluations, NRMSE {100 * result.nrmse:.4f} % "
          f"(noise floor {100 * figures['noise_floor_nrmse']:.4f} %), load {figures['load']:.1f}")
    for k, e in errors.items():
        print(f"  {k:>9}: {100 * e:+7.3f} %{'' if abs(e) <= 0.03 else '   (over 3 %)'}")
    print(f"unseen random record: RMSE fitted / published = {fitted / truth:.4f} (target <= 1.05)")
    print(f"simulate 1e6 samples, varying command + filter: {1e3 * speed['simulate_1e6_s']:.1f} ms "
          f"(target 50 ms); bare step loop {1e3 * speed['reference_loop_1e6_s']:.1f} ms, ratio {speed['ratio']:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return figures


if __name__ == "__main__":
    main()
