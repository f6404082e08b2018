"""Speed of the closed-loop validator against a straightforward scipy ``solve_ivp`` arm.

Run: ``python benchmarks/bench_validation.py``.  Prints

- the numba compile time (a fresh process with an empty numba cache),
- one 5 s step case (PID+IVD, seed preset, 10 kHz) after compilation,
- a 1000-case sweep (kp x current_large x inertia, 10 x 10 x 10),
- the same case with ``scipy.integrate.solve_ivp`` (RK45, Eq. 2-8 as an ODE with
  sign() terms; the straightforward implementation), and the ratio; by default over
  the first second only (``--baseline-duration 5`` for the whole case, minutes),
- ``mrid validate --scenario all --compare-paper`` wall time from a cold process.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from mrid.validation import run_scenarios, simulate, step, sweep
from mrid.validation.conventions import PRESETS
from mrid.validation.simulate import seed_gearbox_table

SEED = {k: v for k, v in PRESETS["seed"].items() if k != "reading"}
DEG = 180.0 / math.pi


def best_of(fn, repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def compile_time() -> tuple[float, float]:
    """First simulate() in a fresh process with an empty numba cache [s]."""
    code = (
        "import time; t=time.perf_counter();"
        "from mrid.validation import simulate, sweep;"
        "simulate(None, 'step', 'PID+IVD'); t1=time.perf_counter();"
        "sweep(None, 'step', 'PID', grid={'kp': [3.0]}); t2=time.perf_counter();"
        "print(t1-t, t2-t1)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True).stdout.split()
    return float(out[0]), float(out[1])


def cli_time() -> float:
    """Wall time of the console script in a new process (numba cache warm) [s]."""
    exe = os.path.join(os.path.dirname(sys.executable), "mrid")
    t0 = time.perf_counter()
    subprocess.run([exe, "validate", "--scenario", "all", "--compare-paper"], capture_output=True,
                   check=True)
    return time.perf_counter() - t0


def solve_ivp_step(table, mode: str = "PID+IVD", duration: float = 5.0):
    """The step under the seed preset with scipy's solve_ivp (RK45): the baseline."""
    from scipy.integrate import solve_ivp

    p0 = {k: float(v[0]) for k, v in table.parameters_at([0.0]).items()}
    p1 = {k: float(v[0]) for k, v in table.parameters_at([1.0]).items()}
    J, gear, tf, kp, ki, kd, kf, fcmax, tmmax = 0.922, 5.0, 0.05, 3.0, 1e-4, 1e-4, 0.003, 0.2, 1.91
    s = DEG  # seed preset: controller and gearbox in degrees
    target = math.radians(10.0)

    def rhs(t, y):
        phi, v, z, ie = y
        err = target - phi
        t_m = kp * s * err + ki * s * ie - kd * s * v + min(max(kf * s * v, -fcmax), fcmax)
        t_m = min(max(t_m, -tmmax), tmmax)
        dev = phi - target
        p = p1 if (mode == "PID+IVD" and v * dev > 0.0) else p0
        vs = s * v
        t_gb = p["c"] * vs + p["alpha"] * z
        dz = -p["gamma"] * abs(vs) * z * abs(z) - p["beta"] * vs * z * z + p["A"] * vs
        acc = (gear * t_m - t_gb - tf * np.sign(v)) / J
        return [v, acc, dz, err]

    t_eval = np.linspace(0.0, duration, int(round(duration * 1e4)) + 1)
    sol = solve_ivp(rhs, (0.0, duration), [0.0, 0.0, 0.0, 0.0], method="RK45", t_eval=t_eval,
                    rtol=1e-6, atol=1e-9, max_step=1e-3)
    return sol


def main() -> None:
    table = seed_gearbox_table("swapped")
    c_single, c_batch = compile_time()
    print(f"compile (fresh cache): simulate {c_single:.2f} s, batch kernel {c_batch:.2f} s")

    simulate(table, "step", "PID+IVD", **SEED)
    t_single = best_of(lambda: simulate(table, "step", "PID+IVD", **SEED))
    t_kernel_only = best_of(lambda: simulate(table, "step", "PID+IVD", record_every=50000, **SEED))
    print(f"one 5 s case (10 kHz, 50 001 samples kept): {1e3 * t_single:.2f} ms "
          f"({1e3 * t_kernel_only:.2f} ms without traces)")

    grid = {"kp": list(np.linspace(1.0, 5.0, 10)), "current_large": list(np.linspace(0.5, 1.0, 10)),
            "inertia": list(np.linspace(0.5, 1.5, 10))}
    sweep(table, "step", "PID+IVD", grid={"kp": [3.0]}, **SEED)
    t0 = time.perf_counter()
    df = sweep(table, "step", "PID+IVD", grid=grid, **SEED)
    t_sweep = time.perf_counter() - t0
    print(f"1000-case sweep (5 s each): {t_sweep:.2f} s ({len(df)} cases)")

    dur = float(sys.argv[sys.argv.index("--baseline-duration") + 1]) \
        if "--baseline-duration" in sys.argv else 1.0
    traj = step(duration=dur)
    t_mrid = best_of(lambda: simulate(table, traj, "PID+IVD", **SEED))
    t0 = time.perf_counter()
    sol = solve_ivp_step(table, duration=dur)
    t_ivp = time.perf_counter() - t0
    r = simulate(table, traj, "PID+IVD", **SEED)
    os_ivp = (sol.y[0].max() - math.radians(10.0)) * DEG
    print(f"first {dur:g} s of the step: solve_ivp (RK45) {t_ivp:.2f} s, {sol.nfev} evaluations, "
          f"success={sol.success}; mrid {1e3 * t_mrid:.2f} ms; ratio {t_ivp / t_mrid:.0f}x "
          "(--baseline-duration 5 for the full case: about 250 s)")
    print(f"  overshoot: mrid {r.metrics.overshoot_deg:.4f} deg, solve_ivp {os_ivp:.4f} deg")

    res = run_scenarios(table, "all", preset="seed")
    assert len(res.responses) == 12
    print(f"mrid validate --scenario all --compare-paper (new process): {cli_time():.2f} s")


if __name__ == "__main__":
    main()
