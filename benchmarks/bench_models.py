"""Speed and memory of mrid's hysteresis models, against a straightforward solve_ivp.

Run: ``python benchmarks/bench_models.py`` (about a minute).  Prints

* numba compile time with a cold cache (in a subprocess with an empty cache
  directory) and the load time with a warm cache;
* samples/s of ``BoucWen.torque`` (exact n = 2 step) for 1e6 and 1e7 samples, on a
  sinusoid and on a random walk (a reversal every few samples: the worst case);
* peak memory of the 1e7-sample evaluation (tracemalloc: everything allocated
  during the call);
* batch throughput (``bouc_wen_torque_batch``, 14 parameter sets) against a loop;
* the other models' throughput;
* the ratio to scipy ``solve_ivp`` (RK45 and Radau, rtol 1e-8) integrating Eq. 3 in
  time on a short record, scaled per sample.

Timings are the best of several runs; the machine is shared, so expect noise.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np
from scipy.integrate import solve_ivp

from mrid.models import (
    BoucWen,
    Dahl,
    HyperbolicTangent,
    Spencer,
    bouc_wen_torque_batch,
    spencer_1997_params,
)
from mrid.seed import TABLE1_ALPHA, TABLE1_C, TABLE1_READINGS

A, BETA, GAMMA = TABLE1_READINGS["text-order"]
MODEL = BoucWen(alpha=TABLE1_ALPHA[0], c=TABLE1_C[0], A=A, beta=BETA, gamma=GAMMA)

_COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
import numpy as np
from mrid.models import BoucWen, bouc_wen_torque_batch
t = np.linspace(0, 1, 100); x = 0.1 * np.sin(6 * t)
m = BoucWen(alpha=100.0, c=0.1, A=1.0, beta=1e4, gamma=10.0)
m.torque(t, x)
t1 = time.perf_counter()
m.with_params(n=1.5).torque(t, x)
t2 = time.perf_counter()
bouc_wen_torque_batch(x, x, np.array([[100.0, 0.1, 1.0, 1e4, 10.0]]))
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def best(fn, repeat=5):
    """Best wall time of ``fn()`` over ``repeat`` runs [s]."""
    out = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t0)
    return out


def signals(n, seed=0):
    """(time, sinusoid, random walk) with n samples at 1 kHz."""
    t = np.arange(n) * 1e-3
    sine = 0.1 * np.sin(2 * np.pi * 1.0 * t)
    walk = np.cumsum(np.random.default_rng(seed).standard_normal(n)) * 1e-3
    return t, sine, walk


def compile_times():
    for label, cache in (("cold cache", tempfile.mkdtemp(prefix="mrid-numba-")), ("warm cache", None)):
        env = dict(os.environ)
        if cache is not None:
            env["NUMBA_CACHE_DIR"] = cache
        r = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True,
                           text=True, check=True)
        n2, gen, batch = (float(s) for s in r.stdout.split())
        print(f"  {label:>10}: import + n=2 kernels {n2:6.2f} s, general-n {gen:6.2f} s, "
              f"batch {batch:6.2f} s")


def throughput():
    for n in (1_000_000, 10_000_000):
        t, sine, walk = signals(n)
        v_sine = np.gradient(sine, t, edge_order=2)
        v_walk = np.gradient(walk, t, edge_order=2)
        MODEL.torque(t[:10], sine[:10], v_sine[:10])
        for label, x, v in (("sinusoid", sine, v_sine), ("random walk", walk, v_walk)):
            dt = best(lambda t=t, x=x, v=v: MODEL.torque(t, x, velocity=v), 5 if n < 5e6 else 3)
            dt_v = best(lambda t=t, x=x: MODEL.torque(t, x), 3 if n < 5e6 else 2)
            print(f"  {n:>10,d} samples, {label:<11}: {dt * 1e3:8.1f} ms  "
                  f"({n / dt / 1e6:6.1f} Msamples/s); velocity derived: {dt_v * 1e3:8.1f} ms")


# The reference compiled kernel: Eq. 3 as one would write it with numba, classical RK4
# in the displacement, REFERENCE_SUBSTEPS steps per sample (on the seed's 1 kHz sinusoid
# its z is within 2e-7 of the exact step; 1 step: 5e-5, 8 steps: 1e-8).
REFERENCE_SUBSTEPS = 4


def _reference_kernel():
    from numba import njit

    @njit(cache=True)
    def rk4_torque(out, x, v, alpha, c, A, beta, gamma, z0, m):
        z = z0
        out[0] = c * v[0] + alpha * z
        for i in range(1, x.shape[0]):
            h = (x[i] - x[i - 1]) / m
            s = 1.0 if h > 0.0 else -1.0
            for _ in range(m):
                k1 = A - (gamma * s * z * abs(z) + beta * z * z)
                y = z + 0.5 * h * k1
                k2 = A - (gamma * s * y * abs(y) + beta * y * y)
                y = z + 0.5 * h * k2
                k3 = A - (gamma * s * y * abs(y) + beta * y * y)
                y = z + h * k3
                k4 = A - (gamma * s * y * abs(y) + beta * y * y)
                z += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            out[i] = c * v[i] + alpha * z

    return rk4_torque


def reference_ratio(n=1_000_000, rounds=5):
    """BoucWen.torque (its automatic n = 2 path, and numpy forced) against the reference
    compiled kernel, interleaved round by round in this process; best of the rounds."""
    from mrid.models import bouc_wen

    t, sine, _ = signals(n)
    v = np.gradient(sine, t, edge_order=2)
    p = MODEL.params
    kern = _reference_kernel()
    out = np.empty(n)

    def ref(m=REFERENCE_SUBSTEPS):
        kern(out, sine, v, p["alpha"], p["c"], p["A"], p["beta"], p["gamma"], 0.0, m)

    chosen = bouc_wen.n2_path(n)
    ref(1)  # compile or load both variants
    ref()
    err = float(np.max(np.abs(out - MODEL.torque(t, sine, velocity=v))) / np.max(np.abs(out)))
    times = {"auto": np.inf, "numpy": np.inf, "reference": np.inf, "rk4_1": np.inf, "rk4_2": np.inf}
    saved = bouc_wen.N2_PATH
    try:
        for _ in range(rounds):
            for key, fn in (("auto", lambda: MODEL.torque(t, sine, velocity=v)),
                            ("reference", ref), ("rk4_1", lambda: ref(1)), ("rk4_2", lambda: ref(2))):
                times[key] = min(times[key], best(fn, 1))
            bouc_wen.N2_PATH = "numpy"
            times["numpy"] = min(times["numpy"], best(lambda: MODEL.torque(t, sine, velocity=v), 1))
            bouc_wen.N2_PATH = saved
    finally:
        bouc_wen.N2_PATH = saved
    r = times["reference"]
    print(f"  {n:,d} samples, sinusoid: BoucWen.torque ({chosen} path) {times['auto'] * 1e3:7.1f} ms, "
          f"reference compiled kernel (RK4, {REFERENCE_SUBSTEPS} steps/sample, rel. diff {err:.0e}) "
          f"{r * 1e3:7.1f} ms: torque/reference {times['auto'] / r:.2f}x")
    print(f"  numpy path forced {times['numpy'] * 1e3:7.1f} ms ({times['numpy'] / r:.2f}x the reference); "
          f"RK4 one step/sample {times['rk4_1'] * 1e3:7.1f} ms, two {times['rk4_2'] * 1e3:7.1f} ms "
          f"(torque/RK4 at 1 and 2 steps: {times['auto'] / times['rk4_1']:.2f}x, "
          f"{times['auto'] / times['rk4_2']:.2f}x)")
    return times


def peak_memory():
    n = 10_000_000
    t, sine, _ = signals(n)
    v = np.gradient(sine, t, edge_order=2)
    for label, kwargs in (("velocity given", {"velocity": v}), ("velocity derived", {})):
        tracemalloc.start()
        MODEL.torque(t, sine, **kwargs)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"  1e7 samples, {label:<16}: peak allocated during the call {peak / 2**20:7.1f} MiB "
              f"(output alone {n * 8 / 2**20:.1f} MiB)")


def batch():
    n = 1_000_000
    t, sine, _ = signals(n)
    v = np.gradient(sine, t, edge_order=2)
    rows = [(a, c, *TABLE1_READINGS[r]) for r in TABLE1_READINGS
            for a, c in zip(TABLE1_ALPHA, TABLE1_C, strict=True)]
    P = np.array(rows)
    bouc_wen_torque_batch(sine[:10], v[:10], P)
    names = ("alpha", "c", "A", "beta", "gamma")
    models = [BoucWen(**dict(zip(names, row, strict=True))) for row in rows]
    dt_b = best(lambda: bouc_wen_torque_batch(sine, v, P), 3)
    dt_l = best(lambda: [m.torque(t, sine, velocity=v) for m in models], 3)
    k = len(rows)
    print(f"  {k} sets x {n:,d} samples: batch {dt_b * 1e3:7.1f} ms "
          f"({k * n / dt_b / 1e6:6.1f} Msamples/s), loop {dt_l * 1e3:7.1f} ms, "
          f"speed-up {dt_l / dt_b:4.2f}x (numba threads: {_threads()})")


def _threads():
    import numba

    return numba.get_num_threads()


def family():
    n = 100_000
    t, sine, _ = signals(n)
    x = 0.01 * sine
    cases = [
        ("BoucWen n=1.5 (adaptive)", BoucWen(alpha=100.0, A=1.0, beta=BETA, gamma=GAMMA, n=1.5), sine),
        ("Spencer 1997, u=1 V", Spencer(**spencer_1997_params(1.0)), x),
        ("Dahl", Dahl(sigma=300.0), sine),
        ("tanh (Kwok)", HyperbolicTangent(), sine),
    ]
    for label, m, xx in cases:
        m.torque(t[:10], xx[:10])
        dt = best(lambda m=m, xx=xx: m.torque(t, xx), 3)
        print(f"  {label:<26}: {n / dt / 1e6:8.2f} Msamples/s ({dt * 1e3:8.1f} ms for {n:,d})")


def scipy_ratio():
    """Eq. 3 in time with solve_ivp over the whole record (the straightforward way)."""
    n = 2_001
    t = np.arange(n) * 1e-3
    w = 2 * np.pi * 1.0
    x = 0.1 * np.sin(w * t)
    v = 0.1 * w * np.cos(w * t)

    def rhs(tt, y):
        vv = 0.1 * w * np.cos(w * tt)
        z = y[0]
        return [-GAMMA * abs(vv) * z * abs(z) - BETA * vv * z * z + A * vv]

    dt_mrid = best(lambda: MODEL.torque(t, x, velocity=v), 20)
    print(f"  mrid exact step: {dt_mrid / n * 1e9:10.1f} ns/sample")
    z_exact = MODEL.z(x)
    for method in ("RK45", "Radau"):
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (t[0], t[-1]), [0.0], method=method, t_eval=t, rtol=1e-8, atol=1e-12)
        dt = time.perf_counter() - t0
        err = np.max(np.abs(sol.y[0] - z_exact)) / np.max(np.abs(z_exact))
        print(f"  solve_ivp {method:<5} (rtol 1e-8, {n} samples): {dt / n * 1e9:10.1f} ns/sample, "
              f"max rel. error of z {err:.1e}, ratio {dt / dt_mrid:9.0f}x slower")


def main(argv=None):
    import argparse

    import numba

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the 1e6-sample torque against the "
                    "reference compiled kernel and solve_ivp")
    quick = ap.parse_args(argv).quick

    print(f"mrid model benchmarks (numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} cpus)")
    if quick:
        print("against scipy solve_ivp on Eq. 3 in time:")
        scipy_ratio()
    else:
        print("compile:")
        compile_times()
    print(f"load average {os.getloadavg()[0]:.2f}")
    print("Bouc-Wen (exact n = 2 step, seed Table 1 text-order reading, 0 A):")
    reference_ratio()
    if quick:
        return
    throughput()
    print("memory:")
    peak_memory()
    print("batch:")
    batch()
    print("other models:")
    family()
    print("against scipy solve_ivp on Eq. 3 in time:")
    scipy_ratio()


if __name__ == "__main__":
    main()
