"""Fitting benchmark (issue 4, "Measured target"): mrid's global fit against a straightforward baseline.

Run: ``python benchmarks/bench_fit.py [--quick] [--repeats N] [--json OUT.json]``
(full run: about 3-5 minutes on a loaded 2-core machine; ``--quick`` about 1 minute).
``main(argv=None)`` returns every figure as a dict (used by ``benchmarks/run_all.py``).

Data (independent of mrid's kernel)
    A device with Table 1's parameters (``mrid.seed``, ``"text-order"`` reading:
    A = 4.9999, beta = 26882.807, gamma = 1, n = 2): 7 currents x 4 cycles of
    10 deg * sin(2 pi 1 Hz t) sampled at 1 kHz, torque ``c*v + alpha*z`` with z from
    scipy ``solve_ivp`` (Radau, rtol 1e-10, atol 1e-12, analytic Jacobian) on the
    analytic sinusoid, Gaussian noise of std 1% of each record's peak |torque|
    (numpy Generator seed :data:`NOISE_SEED`; the bundled dataset uses 20230).  The
    records carry the analytic velocity, as the bundled dataset does.

Baseline (what a user would write from the seed)
    Per current, ``lmfit.minimize(method="least_squares")`` over alpha, c, beta, gamma
    (A = 1 gauge, n = 2, all four bounded below by 0) with the torque from
    ``solve_ivp`` (RK45, default tolerances, ``t_eval`` at the samples, analytic
    velocity in the right-hand side), from the starts :data:`BASELINE_START`
    (mrid's declared defaults), ``max_nfev`` = :data:`BASELINE_MAX_NFEV` residual
    calls per current.  ``--quick`` fits 2 currents and scales the time by 7/2.

mrid
    ``mrid.fitting.fit_global(records)`` with its defaults, after a warm-up call (the
    numba load/compile time is reported separately, and a cold compile is measured
    in a subprocess with an empty numba cache).  Figures: wall time (best and median
    of ``--repeats``), NRMSE against the NRMSE the true parameters give on the same
    noisy samples, gauge invariants (yield torque alpha*sqrt(A/(beta+gamma)),
    pre-yield stiffness alpha*A, shape ratio gamma/beta) against the truth mapped to
    the A = 1 gauge, and the speed ratio baseline/mrid.

Scale
    A global fit over 1.0e6 samples: 6 currents x 5 (amplitude, frequency) pairs,
    30 records of 33.334 s at 1 kHz, run in a subprocess so that its peak memory is
    its own: wall time (best/median), ``ru_maxrss`` (peak RSS of the worker and its
    growth during the fits) and the tracemalloc peak of one more fit (Python and
    numpy allocations; LAPACK work buffers are not traced, RSS sees them).  Memory
    figures are MiB; the "1 GB" target is read strictly as 1e9 bytes (953.7 MiB)
    and applies to the whole worker process (interpreter, numba, data and fit).
    The scale data's z is Radau over two periods of each
    sinusoid, the second one tiled (after the first reversal the Bouc-Wen state is
    periodic: its memory decays like exp(-2 sqrt(A (beta+gamma)) x) per stroke).

NRMSE everywhere is mrid's: RMSE / peak-to-peak of the measured torque over the
samples after mrid's burn-in (0.75 cycle); the aggregate is the RMS over records.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet
from mrid.seed import TABLE1_ALPHA, TABLE1_C, TABLE1_CURRENT, table1_constants

A_TRUE, BETA_TRUE, GAMMA_TRUE = table1_constants("text-order")
AMPLITUDE = math.radians(10.0)  # [rad]
FREQUENCY = 1.0  # [Hz]
RATE = 1000.0  # [Hz]
CYCLES = 4
NOISE = 0.01  # std as a fraction of each record's peak |torque|
NOISE_SEED = 4_2026  # the bundled seed_gearbox uses 20230
SCALE_SEED = 7_2026
#: the baseline's starting values (mrid's declared defaults, the seed gives none), A = 1 gauge
BASELINE_START = {"alpha": 100.0, "c": 0.1, "beta": 1e4, "gamma": 1e3}
#: residual calls per current allowed to the baseline (lmfit counts finite-difference calls too)
BASELINE_MAX_NFEV = 400
#: scale test: (amplitude [deg], frequency [Hz]) pairs (whole number of samples per period)
SCALE_PAIRS = ((2.0, 0.5), (5.0, 1.0), (10.0, 1.0), (10.0, 2.0), (20.0, 2.5))
SCALE_CURRENT_INDEX = (0, 1, 2, 4, 5, 6)  # Table 1 currents 0, 0.2, 0.4, 0.7, 0.9, 1.0 A
SCALE_SAMPLES = 33_334  # per record: 30 x 33334 = 1.00002e6

TARGETS = {"nrmse_ratio": 1.05, "invariant_rel_err": 0.02, "fit_time_s": 1.0,
           "scale_time_s": 10.0,
           "scale_memory_mb": 1e9 / 2**20}  # memory figures are MiB; "1 GB" read strictly as 1e9 B = 953.7 MiB


# ---------------------------------------------------------------- data (independent reference)
def reference_z(t: np.ndarray, amplitude: float, frequency: float, A: float, beta: float,
                gamma: float) -> np.ndarray:
    """z of seed Eq. 3 (n = 2) on x = amplitude*sin(2 pi f t), z(0) = 0: Radau, rtol 1e-10."""
    w = 2.0 * math.pi * frequency

    def rhs(tt, z):
        v = amplitude * w * math.cos(w * tt)
        zz = z[0]
        return [-gamma * abs(v) * zz * abs(zz) - beta * v * zz * zz + A * v]

    def jac(tt, z):
        v = amplitude * w * math.cos(w * tt)
        zz = z[0]
        return [[-2.0 * gamma * abs(v) * abs(zz) - 2.0 * beta * v * zz]]

    sol = solve_ivp(rhs, (float(t[0]), float(t[-1])), [0.0], method="Radau", rtol=1e-10, atol=1e-12,
                    t_eval=t, jac=jac)
    if sol.status != 0:
        raise RuntimeError(f"reference Radau failed: {sol.message}")
    return sol.y[0]


def periodic_reference_z(n: int, amplitude: float, frequency: float) -> np.ndarray:
    """Reference z over n samples: Radau over two periods, the second tiled (steady loop)."""
    period = int(round(RATE / frequency))
    t2 = np.arange(2 * period + 1) / RATE
    z2 = reference_z(t2, amplitude, frequency, A_TRUE, BETA_TRUE, GAMMA_TRUE)
    z = np.empty(n)
    m = min(n, period)
    z[:m] = z2[:m]
    if n > period:
        reps = -(-(n - period) // period)
        z[period:] = np.tile(z2[period:2 * period], reps)[: n - period]
    return z


def _record(t, x, v, z, current, alpha, c, rng, test) -> tuple[LoopRecord, np.ndarray]:
    clean = c * v + alpha * z
    noisy = clean + rng.normal(0.0, NOISE * float(np.max(np.abs(clean))), t.size)
    return (LoopRecord(time=t, displacement=x, load=noisy, velocity=v, current=float(current),
                       kind="rotary", test=test), clean)


def make_dataset() -> tuple[RecordSet, dict[str, np.ndarray], float]:
    """The 7 x 4-cycle records, the noise-free torque per test, and the reference's time [s]."""
    t = np.arange(int(round(CYCLES * RATE / FREQUENCY))) / RATE
    w = 2.0 * math.pi * FREQUENCY
    x = AMPLITUDE * np.sin(w * t)
    v = AMPLITUDE * w * np.cos(w * t)
    t0 = time.perf_counter()
    z = reference_z(t, AMPLITUDE, FREQUENCY, A_TRUE, BETA_TRUE, GAMMA_TRUE)
    t_ref = time.perf_counter() - t0
    rng = np.random.default_rng(NOISE_SEED)
    records, clean = [], {}
    for current, alpha, c in zip(TABLE1_CURRENT, TABLE1_ALPHA, TABLE1_C, strict=True):
        rec, cl = _record(t, x, v, z, current, alpha, c, rng, f"bench_{current:.1f}A")
        records.append(rec)
        clean[rec.test] = cl
    return RecordSet(records, metadata={"source": "bench_fit"}), clean, t_ref


def make_scale_dataset() -> tuple[RecordSet, dict[str, np.ndarray]]:
    """30 records (6 currents x 5 amplitude/frequency pairs) of 33334 samples: 1.0e6 samples."""
    t = np.arange(SCALE_SAMPLES) / RATE
    rng = np.random.default_rng(SCALE_SEED)
    records, clean = [], {}
    for amp_deg, freq in SCALE_PAIRS:
        amp, w = math.radians(amp_deg), 2.0 * math.pi * freq
        x = amp * np.sin(w * t)
        v = amp * w * np.cos(w * t)
        z = periodic_reference_z(t.size, amp, freq)
        for k in SCALE_CURRENT_INDEX:
            current = TABLE1_CURRENT[k]
            rec, cl = _record(t, x, v, z, current, TABLE1_ALPHA[k], TABLE1_C[k], rng,
                              f"scale_{current:.1f}A_{amp_deg:g}deg_{freq:g}Hz")
            records.append(rec)
            clean[rec.test] = cl
    return RecordSet(records, metadata={"source": "bench_fit scale"}), clean


# ---------------------------------------------------------------- figures of merit
def truth_gauge1() -> dict[str, Any]:
    """True parameters in the A = 1 gauge (z -> s z, s = 1/A: beta/s, gamma/s, alpha/s for n = 2)."""
    s = 1.0 / A_TRUE
    return {"alpha": TABLE1_ALPHA / s, "c": TABLE1_C, "A": 1.0, "beta": BETA_TRUE / s, "gamma": GAMMA_TRUE / s}


def invariants(alpha, A, beta, gamma) -> dict[str, Any]:
    """Yield torque, pre-yield stiffness, shape ratio (Ma et al. 2004), n = 2."""
    alpha = np.asarray(alpha, dtype=float)
    return {"yield_torque": alpha * math.sqrt(A / (beta + gamma)), "preyield_stiffness": alpha * A,
            "shape_ratio": gamma / beta}


def nrmse_masked(measured: np.ndarray, predicted: np.ndarray, mask: np.ndarray) -> float:
    """RMSE / peak-to-peak of the measured torque over the masked samples."""
    m, p = measured[mask], predicted[mask]
    return float(np.sqrt(np.mean((m - p) ** 2)) / np.ptp(m))


def assess(res, clean: dict[str, np.ndarray], index: dict[float, int]) -> dict[str, Any]:
    """NRMSE against the truth's on the same samples, and invariant errors in the A = 1 gauge."""
    fit_n, true_n = [], []
    for r in res.records:
        fit_n.append(r.nrmse)
        true_n.append(nrmse_masked(r.measured, clean[r.test], r.mask))
    fit_rms = float(np.sqrt(np.mean(np.square(fit_n))))
    true_rms = float(np.sqrt(np.mean(np.square(true_n))))
    v = res.values
    g1 = truth_gauge1()
    rows = [index[round(float(cur), 6)] for cur in res.currents]
    inv_fit = invariants(v["alpha"], float(v["A"][0]), float(v["beta"][0]), float(v["gamma"][0]))
    inv_true = invariants(g1["alpha"][rows], 1.0, g1["beta"], g1["gamma"])
    rel = {k: float(np.max(np.abs(np.asarray(inv_fit[k]) / np.asarray(inv_true[k]) - 1.0))) for k in inv_fit}
    rel["c"] = float(np.max(np.abs(v["c"] / g1["c"][rows] - 1.0)))
    return {"nrmse_fit": fit_rms, "nrmse_true": true_rms, "nrmse_ratio": fit_rms / true_rms,
            "nrmse_ratio_worst_record": float(np.max(np.array(fit_n) / np.array(true_n))),
            "nrmse_fit_per_record": fit_n, "nrmse_true_per_record": true_n,
            "invariant_rel_err": rel,
            "beta_A1": float(v["beta"][0]), "gamma_A1": float(v["gamma"][0]),
            "beta_true_A1": float(g1["beta"]), "gamma_true_A1": float(g1["gamma"]),
            "shape_ratio_fit": float(inv_fit["shape_ratio"]), "shape_ratio_true": float(inv_true["shape_ratio"]),
            "shape_ratio_stderr": float(res.invariants()["shape_ratio"]["stderr"][0]),
            "n_evaluations": int(res.n_evaluations)}


# ---------------------------------------------------------------- baseline
def baseline_fit(rec: LoopRecord, mask: np.ndarray, max_nfev: int) -> dict[str, Any]:
    """Per-current lmfit least_squares around solve_ivp RK45 (default tolerances), A = 1, n = 2."""
    import lmfit

    t, y = rec.time, rec.load
    w = 2.0 * math.pi * FREQUENCY
    v = AMPLITUDE * w * np.cos(w * t)

    def torque(p):
        alpha, c, beta, gamma = p["alpha"].value, p["c"].value, p["beta"].value, p["gamma"].value

        def rhs(tt, z):
            vv = AMPLITUDE * w * math.cos(w * tt)
            zz = z[0]
            return [-gamma * abs(vv) * zz * abs(zz) - beta * vv * zz * zz + 1.0 * vv]

        sol = solve_ivp(rhs, (float(t[0]), float(t[-1])), [0.0], t_eval=t)
        if sol.status != 0 or sol.y.shape[1] != t.size:
            return np.full(t.size, np.nan)
        return c * v + alpha * sol.y[0]

    def residual(p):
        out = torque(p) - y
        return np.where(np.isfinite(out), out, 1e6)

    params = lmfit.Parameters()
    for name, value in BASELINE_START.items():
        params.add(name, value=value, min=0.0)
    t0 = time.perf_counter()
    out = lmfit.minimize(residual, params, method="least_squares", max_nfev=max_nfev)
    elapsed = time.perf_counter() - t0
    fitted = {n: float(out.params[n].value) for n in BASELINE_START}
    pred = torque(out.params)
    return {"current": rec.current, "time_s": elapsed, "nfev": int(out.nfev),
            "nrmse": nrmse_masked(y, pred, mask) if np.all(np.isfinite(pred)) else math.nan,
            "params": fitted, "message": str(out.message),
            "beta_moved_rel": fitted["beta"] / BASELINE_START["beta"] - 1.0,
            "gamma_moved_rel": fitted["gamma"] / BASELINE_START["gamma"] - 1.0}


# ---------------------------------------------------------------- timing helpers
def _timed_fits(records, repeats: int):
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fit_global(records)
        times.append(time.perf_counter() - t0)
    return times, res


def _stats(times: list[float]) -> dict[str, Any]:
    return {"best": min(times), "median": statistics.median(times), "max": max(times), "all": times}


_COLD_COMPILE = """
import time, math
t0 = time.perf_counter()
import numpy as np
from mrid.fitting import fit_global
from mrid.loops import LoopRecord
t1 = time.perf_counter()
t = np.arange(3000) / 1000.0
x = 0.1 * np.sin(2 * math.pi * t)
v = 0.2 * math.pi * np.cos(2 * math.pi * t)
y = 0.1 * v + 100 * np.tanh(30 * x)
fit_global([LoopRecord(time=t, displacement=x, load=y, velocity=v, current=0.0)])
t2 = time.perf_counter()
fit_global([LoopRecord(time=t, displacement=x, load=y, velocity=v, current=0.0)])
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def cold_compile() -> dict[str, float]:
    """Import, first fit (numba compiles: empty cache) and second fit, in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", _COLD_COMPILE], env=env, capture_output=True,
                             text=True, check=True)
    imp, first, second = map(float, out.stdout.split())
    return {"import_s": imp, "first_fit_s": first, "second_fit_s": second, "compile_s": first - second}


# ---------------------------------------------------------------- scale (subprocess worker)
def scale_worker(repeats: int) -> dict[str, Any]:
    """Runs in its own interpreter: data, warm-up, timed fits, RSS growth, tracemalloc peak."""
    t0 = time.perf_counter()
    records, clean = make_scale_dataset()
    t_data = time.perf_counter() - t0
    n_samples = int(sum(r.time.size for r in records))
    fit_global(make_small_warmup())  # numba load / compile outside the timings
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # [MiB] (Linux: kiB)
    times, res = _timed_fits(records, repeats)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    fit_global(records)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    index = {round(float(c), 6): k for k, c in enumerate(TABLE1_CURRENT)}
    quality = assess(res, clean, index)
    data_mb = sum(a.nbytes for r in records for a in (r.time, r.displacement, r.velocity, r.load)) / 2**20
    return {"n_records": len(records), "n_samples": n_samples, "data_s": t_data, "time_s": _stats(times),
            "rss_before_fit_mb": rss0, "rss_peak_mb": rss1, "rss_growth_mb": rss1 - rss0,
            "tracemalloc_peak_mb": peak / 2**20, "input_arrays_mb": data_mb,
            "nrmse_ratio": quality["nrmse_ratio"], "invariant_rel_err": quality["invariant_rel_err"],
            "n_evaluations": quality["n_evaluations"], "nrmse_fit": quality["nrmse_fit"]}


def make_small_warmup():
    """A 1-record problem that compiles/loads every kernel the fit uses."""
    t = np.arange(2000) / RATE
    x = 0.1 * np.sin(2 * math.pi * t)
    v = 0.2 * math.pi * np.cos(2 * math.pi * t)
    y = 0.1 * v + 100.0 * np.tanh(30.0 * x)
    return [LoopRecord(time=t, displacement=x, load=y, velocity=v, current=0.0)]


def run_scale(repeats: int) -> dict[str, Any]:
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--scale-worker", "--repeats", str(repeats)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"scale worker failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- report
def _row(rows, figure, value, target, ok):
    rows.append((figure, value, target, "" if ok is None else ("PASS" if ok else "FAIL")))


def print_table(fig: dict[str, Any]) -> None:
    m, b, q = fig["mrid"], fig["baseline"], fig["mrid"]["quality"]
    rows: list[tuple[str, str, str, str]] = []
    _row(rows, "reference z (Radau rtol 1e-10), 7x4000 samples", f"{fig['data']['reference_s']:.2f} s", "", None)
    scaled = " (2 currents x 7/2)" if b["scaled"] else ""
    _row(rows, f"baseline time, 7 currents{scaled}", f"{b['time_7_s']:.1f} s", "(seed: ~75 s)", None)
    _row(rows, "baseline NRMSE worst / median current",
         f"{b['nrmse_max']:.4f} / {b['nrmse_median']:.4f}", f"noise floor {q['nrmse_true']:.4f}", None)
    _row(rows, "baseline beta, gamma moved from start (max |rel|)",
         f"{b['beta_moved_max']:.2e}, {b['gamma_moved_max']:.2e}", "", None)
    c = m["compile"]
    _row(rows, "numba cold compile (subprocess, empty cache)", f"{c['compile_s']:.1f} s", "reported apart", None)
    _row(rows, "first fit_global in this process (cache load)", f"{m['warmup_s']:.2f} s", "", None)
    ts = m["time_s"]
    _row(rows, f"mrid fit_global time best / median (of {len(ts['all'])})",
         f"{ts['best']:.3f} / {ts['median']:.3f} s", f"< {TARGETS['fit_time_s']:g} s",
         ts["median"] < TARGETS["fit_time_s"])
    _row(rows, "mrid fit_global time spread (min..max)", f"{ts['best']:.3f}..{ts['max']:.3f} s", "", None)
    _row(rows, "mrid NRMSE (RMS over records) / truth's", f"{q['nrmse_fit']:.5f} / {q['nrmse_true']:.5f}", "", None)
    _row(rows, "NRMSE ratio fit/truth (aggregate)", f"{q['nrmse_ratio']:.4f}", f"<= {TARGETS['nrmse_ratio']}",
         q["nrmse_ratio"] <= TARGETS["nrmse_ratio"])
    _row(rows, "NRMSE ratio fit/truth (worst record)", f"{q['nrmse_ratio_worst_record']:.4f}",
         f"<= {TARGETS['nrmse_ratio']}", q["nrmse_ratio_worst_record"] <= TARGETS["nrmse_ratio"])
    tol = TARGETS["invariant_rel_err"]
    for k, label in (("yield_torque", "yield torque (max over currents)"),
                     ("preyield_stiffness", "pre-yield stiffness (max over currents)"),
                     ("shape_ratio", "shape ratio gamma/beta")):
        e = q["invariant_rel_err"][k]
        _row(rows, f"rel. error {label}", f"{e:.2e}", f"< {tol:.0%}", e < tol)
    _row(rows, "  shape ratio fit +- stderr / truth",
         f"{q['shape_ratio_fit']:.4e} +- {q['shape_ratio_stderr']:.1e} / {q['shape_ratio_true']:.4e}", "", None)
    _row(rows, "rel. error c (max over currents)", f"{q['invariant_rel_err']['c']:.2e}", "(info)", None)
    _row(rows, "residual evaluations (mrid)", f"{q['n_evaluations']}", "", None)
    _row(rows, "SPEED RATIO baseline / mrid (median)", f"{fig['speed_ratio_median']:.0f}x", "", None)
    _row(rows, "SPEED RATIO baseline / mrid (best)", f"{fig['speed_ratio_best']:.0f}x", "", None)
    s = fig.get("scale")
    if s:
        st = s["time_s"]
        _row(rows, f"scale: {s['n_records']} records, {s['n_samples']:.3g} samples, time best / median",
             f"{st['best']:.2f} / {st['median']:.2f} s", f"< {TARGETS['scale_time_s']:g} s",
             st["median"] < TARGETS["scale_time_s"])
        _row(rows, "scale: time spread (min..max)", f"{st['best']:.2f}..{st['max']:.2f} s", "", None)
        cap = f"< {TARGETS['scale_memory_mb']:.0f} MiB (1 GB)"
        _row(rows, "scale: peak RSS of worker (ru_maxrss)",
             f"{s['rss_peak_mb']:.0f} MiB = {s['rss_peak_mb'] * 2**20 / 1e9:.2f} GB", cap,
             s["rss_peak_mb"] < TARGETS["scale_memory_mb"])
        _row(rows, "scale: RSS before the fits (imports, data)", f"{s['rss_before_fit_mb']:.0f} MiB", "", None)
        _row(rows, "scale: RSS growth during fits", f"{s['rss_growth_mb']:.0f} MiB", "", None)
        _row(rows, "scale: tracemalloc peak of one fit", f"{s['tracemalloc_peak_mb']:.0f} MiB", cap,
             s["tracemalloc_peak_mb"] < TARGETS["scale_memory_mb"])
        _row(rows, "scale: input arrays (t, x, v, T)", f"{s['input_arrays_mb']:.0f} MiB", "", None)
        _row(rows, "scale: NRMSE ratio fit/truth", f"{s['nrmse_ratio']:.4f}", f"<= {TARGETS['nrmse_ratio']}",
             s["nrmse_ratio"] <= TARGETS["nrmse_ratio"])
        e = max(s["invariant_rel_err"][k] for k in ("yield_torque", "preyield_stiffness", "shape_ratio"))
        _row(rows, "scale: worst invariant rel. error", f"{e:.2e}", f"< {tol:.0%}", e < tol)
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    head = ("figure", "value", "target", "pass")
    w = [max(wi, len(h)) for wi, h in zip(w, head, strict=True)]
    line = "  ".join(h.ljust(wi) for h, wi in zip(head, w, strict=True))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(c.ljust(wi) for c, wi in zip(r, w, strict=True)))
    print()
    print("baseline per current: current, time [s], nfev, NRMSE, beta, gamma, message")
    for r in b["per_current"]:
        p = r["params"]
        print(f"  {r['current']:.1f} A  {r['time_s']:6.1f}  {r['nfev']:4d}  {r['nrmse']:.4f}  "
              f"{p['beta']:.6g}  {p['gamma']:.6g}  {r['message'][:60]}")


def source_state() -> str:
    """git HEAD of the mrid checkout and whether src/mrid has uncommitted changes (timings depend on it)."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "../src/mrid"], cwd=here,
                               capture_output=True, text=True, check=True).stdout.split("\n")
        dirty = [d[3:] for d in dirty if d.strip()]
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return f"{head}" + (f" + uncommitted changes in {', '.join(dirty)}" if dirty else " (clean)")


# ---------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="baseline on 2 currents (time scaled by 7/2)")
    ap.add_argument("--repeats", type=int, default=None, help="timed mrid fits (default 5, quick 3)")
    ap.add_argument("--no-scale", action="store_true", help="skip the 1e6-sample test")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--scale-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args([] if argv is None else argv)  # None: defaults (for run_all.py), not sys.argv
    repeats = args.repeats or (3 if args.quick else 5)
    if args.scale_worker:
        out = scale_worker(repeats)
        print(json.dumps(out))
        return out

    fig: dict[str, Any] = {"quick": args.quick, "targets": TARGETS, "source_state": source_state()}
    print(f"mrid source: {fig['source_state']}", flush=True)
    records, clean, t_ref = make_dataset()
    fig["data"] = {"n_records": len(records), "n_samples": int(sum(r.time.size for r in records)),
                   "reference_s": t_ref, "noise_seed": NOISE_SEED}
    index = {round(float(c), 6): k for k, c in enumerate(TABLE1_CURRENT)}

    # mrid: compile apart, warm-up, then timed fits
    compile_info = cold_compile()
    t0 = time.perf_counter()
    fit_global(make_small_warmup())
    warm = time.perf_counter() - t0
    times, res = _timed_fits(records, repeats)
    fig["mrid"] = {"compile": compile_info, "warmup_s": warm, "time_s": _stats(times),
                   "quality": assess(res, clean, index)}

    # baseline, same process, same samples for the NRMSE
    masks = {r.test: r.mask for r in res.records}
    chosen = [records[0], records[len(records) - 1]] if args.quick else list(records)
    per = [baseline_fit(r, masks[r.test], BASELINE_MAX_NFEV) for r in chosen]
    total = sum(p["time_s"] for p in per)
    nr = [p["nrmse"] for p in per]
    fig["baseline"] = {
        "per_current": per, "scaled": args.quick, "time_measured_s": total,
        "time_7_s": total * len(records) / len(chosen), "max_nfev": BASELINE_MAX_NFEV, "start": BASELINE_START,
        "nrmse_max": float(np.nanmax(nr)), "nrmse_median": float(np.nanmedian(nr)),
        "beta_moved_max": float(max(abs(p["beta_moved_rel"]) for p in per)),
        "gamma_moved_max": float(max(abs(p["gamma_moved_rel"]) for p in per))}
    fig["speed_ratio_median"] = fig["baseline"]["time_7_s"] / fig["mrid"]["time_s"]["median"]
    fig["speed_ratio_best"] = fig["baseline"]["time_7_s"] / fig["mrid"]["time_s"]["best"]

    if not args.no_scale:
        fig["scale"] = run_scale(1 if args.quick else 3)

    q, ts = fig["mrid"]["quality"], fig["mrid"]["time_s"]
    inv_ok = all(q["invariant_rel_err"][k] < TARGETS["invariant_rel_err"]
                 for k in ("yield_torque", "preyield_stiffness", "shape_ratio"))
    passes = {"fit_time": ts["median"] < TARGETS["fit_time_s"],
              "nrmse_ratio": q["nrmse_ratio"] <= TARGETS["nrmse_ratio"], "invariants": inv_ok}
    if "scale" in fig:
        s = fig["scale"]
        passes["scale_time"] = s["time_s"]["median"] < TARGETS["scale_time_s"]
        passes["scale_memory"] = max(s["rss_peak_mb"], s["tracemalloc_peak_mb"]) < TARGETS["scale_memory_mb"]
    fig["pass"] = passes
    print_table(fig)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(fig, fh, indent=1, default=float)
    return fig


if __name__ == "__main__":
    main(sys.argv[1:])
