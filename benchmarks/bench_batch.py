"""Scaling of ``mrid batch`` and distributed sweeps on a local Dask cluster.

Run: ``python benchmarks/bench_batch.py`` (full sizes: 13 devices, a 1e5-case sweep;
about 10 minutes on a quiet 2-core machine) or ``--quick`` (13 small devices and a
4000-case sweep, about a minute).  Prints

- a batch of 13 devices (:func:`mrid.fit_many`) on a LocalCluster of 2 workers
  against the same batch on a LocalCluster of 1 worker; target ratio <= 0.65,
- a closed-loop sweep (:func:`mrid.batch.sweep_on`) on the 2-worker cluster against
  the serial sweep in this process on one numba thread (the same kernel, one core);
  parallel efficiency = T_serial / (workers x T_cluster), target >= 80 %.  The
  in-process sweep on all numba threads is printed beside it for reference,
- the per-task overhead: wall time per empty task of :func:`mrid.batch.map_tasks`
  with one item per task (scheduling, serialisation, the round trip); target <= 50 ms.

Cluster start-up (process spawn, imports, the numba warm-up) is timed apart, not
inside the figures: it is paid once per run, whatever the size.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def write_devices(folder: Path, n: int, *, cycles: float, fs: float) -> list[Path]:
    """``n`` rotary units at 4 currents whose alpha differs by a few percent [CSV]."""
    from mrid.loops import LoopRecord, RecordSet, write_loops
    from mrid.models import BoucWen

    t = np.arange(0.0, cycles, 1.0 / fs)
    x = 0.12 * np.sin(2 * np.pi * 1.5 * t)
    paths = []
    for k in range(n):
        rng = np.random.default_rng(100 + k)
        records = []
        for j, current in enumerate((0.0, 0.3, 0.6, 1.0)):
            model = BoucWen(alpha=(6.0 + 12.0 * current) * (1 + 0.03 * np.sin(k)), c=0.5 + current,
                            A=1.0, beta=400.0, gamma=300.0, n=2.0)
            load = model.torque(t, x)
            records.append(LoopRecord(t, x, load + rng.normal(0, 0.01 * np.abs(load).max(), t.size), current,
                                      test=f"i{j}", frequency=1.5))
        paths.append(folder / f"unit{k:02d}.csv")
        write_loops(RecordSet(records), paths[-1])
    return paths


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def bench_fleet(paths: list[Path], out: Path) -> None:
    from mrid import batch

    times = {}
    loads = []
    for workers in (1, 2):
        loads.append(os.getloadavg()[0])
        t0 = time.perf_counter()
        with batch.local_client(workers) as client:
            t_up = time.perf_counter() - t0
            times[workers], summary = timed(lambda c=client, w=workers: batch.fit_many(
                paths, c, out_dir=out / str(w), force=True))
        ok = int((summary["status"] == "ok").sum())
        print(f"batch of {len(paths)} devices, {workers} worker(s): {times[workers]:7.2f} s "
              f"(cluster start {t_up:.1f} s; {ok} ok; median fit {summary['fit_time[s]'].median():.2f} s)")
    loads.append(os.getloadavg()[0])
    print(f"  ratio 2 workers / 1 worker: {times[2] / times[1]:.3f}  (target <= 0.65); parallel efficiency "
          f"T1 / (2 x T2) {times[1] / (2 * times[2]):.1%}; load average {loads[0]:.2f} before, "
          f"{loads[1]:.2f} between, {loads[2]:.2f} after, on {os.cpu_count()} cores (other load takes cores "
          "from the 2 workers, not from the 1)")


def bench_sweep(n_cases: int, threads: bool = True) -> None:
    import numba

    from mrid import batch
    from mrid.validation import sweep

    kp = np.linspace(1.0, 4.0, 50)
    rest = n_cases // kp.size
    grid = {"kp": kp, "current_large": np.linspace(0.3, 1.0, rest)}
    opts = {"pid_units": "deg", "fc_units": "deg", "gearbox_units": "deg"}
    sweep(None, "step", "PID+IVD", grid={"kp": [2.0]}, **opts)  # compiled before timing
    all_threads = numba.get_num_threads()
    numba.set_num_threads(1)
    t_serial, serial = timed(lambda: sweep(None, "step", "PID+IVD", grid=grid, **opts))
    numba.set_num_threads(all_threads)
    t_threads = timed(lambda: sweep(None, "step", "PID+IVD", grid=grid, **opts))[0] if threads else float("nan")
    with batch.local_client(2) as client:
        workers = batch.n_workers(client)
        batch.sweep_on(client, None, "step", "PID+IVD", grid={"kp": [2.0]}, **opts)  # workers warm
        t_cluster, parallel = timed(lambda: batch.sweep_on(client, None, "step", "PID+IVD", grid=grid, **opts))
    same = np.allclose(serial["overshoot_deg"], parallel["overshoot_deg"], rtol=0, atol=0, equal_nan=True)
    print(f"sweep of {len(serial)} step cases: serial 1 thread {t_serial:7.2f} s, in-process "
          f"{all_threads} numba threads {t_threads:7.2f} s, cluster of {workers} workers {t_cluster:7.2f} s "
          f"(rows identical: {same})")
    print(f"  parallel efficiency T_serial / ({workers} x T_cluster): {t_serial / (workers * t_cluster):.1%}  "
          "(target >= 80 %)")


def bench_overhead(n_tasks: int) -> None:
    from mrid import batch

    with batch.local_client(2) as client:
        batch.map_tasks(abs, list(range(8)), client=client, chunk=1)
        t, _ = timed(lambda: batch.map_tasks(abs, list(range(n_tasks)), client=client, chunk=1))
    print(f"per-task overhead: {1e3 * t / n_tasks:.1f} ms per empty task ({n_tasks} tasks, 2 workers)  "
          "(target <= 50 ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small devices and a 4000-case sweep")
    parser.add_argument("--cases", type=int, help="sweep cases (default 1e5, quick 4000)")
    parser.add_argument("--only", choices=["fleet", "sweep", "overhead"], action="append")
    parser.add_argument("--no-threads", action="store_true",
                        help="skip the in-process multi-threaded sweep (saves a third of the sweep's time)")
    args = parser.parse_args()
    only = set(args.only or ["fleet", "sweep", "overhead"])
    print(f"machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        if "fleet" in only:
            cycles, fs = (3.0, 500.0) if args.quick else (6.0, 2000.0)
            bench_fleet(write_devices(Path(tmp), 13, cycles=cycles, fs=fs), Path(tmp) / "out")
    if "sweep" in only:
        bench_sweep(args.cases or (4000 if args.quick else 100_000), threads=not args.no_threads)
    if "overhead" in only:
        bench_overhead(200 if args.quick else 1000)


if __name__ == "__main__":
    main()
