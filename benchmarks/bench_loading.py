"""Loading a 10-million-row loop CSV (~400 MB): time and peak memory against the targets.

Targets (issue 2): under 30 s and under 2 GB peak memory.  The baseline is a plain
``pandas.read_csv`` with the default (C) engine in the same process.

    python benchmarks/bench_loading.py [--rows N] [--keep DIR] [--baseline-src DIR]

Writes the file with pyarrow into a temporary folder (removed afterwards), then
measures in this process, alternately and twice each (best time, worst peak RSS
polled per task):

1. ``mrid.loops.read_loops`` (pandas pyarrow engine, validation, grouping into
   records, SI conversion);
2. ``pandas.read_csv(path)`` with the default engine (parsing only);
3. with ``--baseline-src DIR`` (the ``src`` folder of another mrid checkout, e.g. the
   previous release): that version's ``read_loops``, imported as ``mrid_baseline``
   in this same process, so the ratio of the two readers is measured under the
   same load.

Then the measured-current grouping (issue 10): ``mrid.loops.setpoints.group_setpoints``
on 10 million samples of a logged current (10 setpoints, 2 mA noise, 1 mA drift),
best of three after one warm-up call (wall and CPU time: the CPU time
is the figure on a shared machine); target: under 1 s added to a load.
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

TARGET_SECONDS = 30.0
TARGET_BYTES = 2 * 1024 ** 3
TARGET_GROUPING_SECONDS = 1.0


def make_csv(path: Path, rows: int, records: int = 10) -> None:
    """Long-format CSV: 10 records at 10 kHz, 1 Hz sine, torque with noise (~40 B/row)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.csv as pacsv

    rng = np.random.default_rng(0)
    per = rows // records
    with pacsv.CSVWriter(path, pa.schema([("time[s]", pa.float64()), ("current[A]", pa.float64()),
                                          ("displacement[deg]", pa.float64()),
                                          ("torque[N*m]", pa.float64())])) as writer:
        for k in range(records):
            t = np.arange(per) / 1e4
            x = np.round(10 * np.sin(2 * np.pi * t), 7)
            y = np.round(2 * np.cos(2 * np.pi * t) + 0.02 * rng.normal(size=per), 6)
            writer.write_table(pa.table({
                "time[s]": t, "current[A]": np.full(per, 0.1 * k),
                "displacement[deg]": x, "torque[N*m]": y}))


class PeakRSS:
    """Peak resident set size of this process during a ``with`` block (polled every 5 ms)."""

    def __init__(self) -> None:
        self.peak = 0
        self._stop = threading.Event()

    @staticmethod
    def current() -> int:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    def _poll(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.current())
            time.sleep(0.005)

    def __enter__(self) -> PeakRSS:
        self.peak = self.current()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.current())


BASELINE: dict = {}


def load_baseline(src: Path) -> None:
    """Import ``src/mrid`` as the package ``mrid_baseline`` (its loops use relative imports)."""
    import importlib
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "mrid_baseline", src / "mrid" / "__init__.py", submodule_search_locations=[str(src / "mrid")])
    module = importlib.util.module_from_spec(spec)
    sys.modules["mrid_baseline"] = module
    spec.loader.exec_module(module)
    BASELINE["read_loops"] = importlib.import_module("mrid_baseline.loops").read_loops


def measure(task: str, path: Path) -> dict:
    """Seconds and peak RSS of one loading task, in this process."""
    gc.collect()
    with PeakRSS() as rss:
        t0 = time.perf_counter()
        if task in ("mrid", "baseline"):
            from mrid.loops import read_loops

            rs = (read_loops if task == "mrid" else BASELINE["read_loops"])(path)
            n = sum(r.n_samples for r in rs)
        else:
            import pandas as pd

            rs = pd.read_csv(path)
            n = len(rs)
        seconds = time.perf_counter() - t0
    del rs
    gc.collect()
    return {"task": task, "seconds": seconds, "peak_bytes": rss.peak, "rows": n}


def measure_grouping(rows: int, setpoints: int = 10) -> dict:
    """Seconds to cut a measured current of ``rows`` samples into its setpoints."""
    import numpy as np

    from mrid.loops.setpoints import group_setpoints

    rng = np.random.default_rng(1)
    current = (np.repeat(np.linspace(0.0, 1.0, setpoints), rows // setpoints)
               + rng.normal(0.0, 2e-3, rows // setpoints * setpoints)
               + np.linspace(0.0, 1e-3, rows // setpoints * setpoints))
    group_setpoints(current)  # numba: compile or load the cached kernel
    times, cpu = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        runs = group_setpoints(current)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"seconds": min(times), "cpu_seconds": min(cpu), "records": len(runs),
            "rows": current.shape[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=10_000_000)
    parser.add_argument("--keep", type=Path, help="write the CSV in this folder and keep it")
    parser.add_argument("--baseline-src", type=Path,
                        help="src folder of another mrid version to compare read_loops with")
    parser.add_argument("--write", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    tasks = ("mrid", "pandas") + (("baseline",) if args.baseline_src else ())
    if args.baseline_src:
        load_baseline(args.baseline_src)
    if args.write:
        make_csv(args.write, args.rows)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        path = folder / "loops_10M.csv"
        t0 = time.perf_counter()
        # written by a child process, so the writer's memory is not counted here
        subprocess.run([sys.executable, __file__, "--write", str(path), "--rows", str(args.rows)],
                       check=True)
        size = os.path.getsize(path)
        print(f"wrote {args.rows:,} rows, {size / 1e6:.0f} MB in {time.perf_counter() - t0:.1f} s")
        import numpy  # noqa: F401  (import costs outside the measurements)
        import pandas  # noqa: F401

        base_rss = PeakRSS.current()
        # alternate the two, twice: the first read in a fresh process pays for the
        # allocator's first touch of ~1 GB; report each task's best time, worst peak
        runs = [measure(task, path) for task in tasks + tasks]
        for r in runs:
            print(f"  {r['task']:7s} {r['seconds']:6.2f} s, "
                  f"peak RSS {r['peak_bytes'] / 2**30:.2f} GiB")
        best = {task: {"seconds": min(r["seconds"] for r in runs if r["task"] == task),
                       "peak_bytes": max(r["peak_bytes"] for r in runs if r["task"] == task)}
                for task in tasks}
        mrid, base = best["mrid"], best["pandas"]
    gib = 2 ** 30
    ok_t = mrid["seconds"] < TARGET_SECONDS
    ok_m = mrid["peak_bytes"] < TARGET_BYTES
    print(f"process RSS before loading: {base_rss / gib:.2f} GiB")
    print("read_loops      : "
          f"{mrid['seconds']:6.2f} s, peak RSS {mrid['peak_bytes'] / gib:.2f} GiB "
          f"(targets < {TARGET_SECONDS:.0f} s: {'OK' if ok_t else 'MISSED'}, "
          f"< 2 GiB: {'OK' if ok_m else 'MISSED'})")
    print("pandas C engine : "
          f"{base['seconds']:6.2f} s, peak RSS {base['peak_bytes'] / gib:.2f} GiB "
          "(parse only, no validation)")
    print(f"ratio read_loops / pandas.read_csv default: time "
          f"{mrid['seconds'] / base['seconds']:.2f}, peak RSS "
          f"{mrid['peak_bytes'] / base['peak_bytes']:.2f}")
    if "baseline" in best:
        old = best["baseline"]
        print(f"baseline read_loops ({args.baseline_src}): {old['seconds']:6.2f} s, peak RSS "
              f"{old['peak_bytes'] / gib:.2f} GiB")
        print(f"ratio read_loops / baseline read_loops: time {mrid['seconds'] / old['seconds']:.2f}, "
              f"peak RSS {mrid['peak_bytes'] / old['peak_bytes']:.2f} (target <= 1.2 each)")
    grouping = measure_grouping(args.rows)
    ok_g = grouping["seconds"] < TARGET_GROUPING_SECONDS
    print(f"measured-current grouping: {grouping['rows']:,} rows -> {grouping['records']} records "
          f"in {grouping['seconds']:.2f} s wall, {grouping['cpu_seconds']:.2f} s CPU "
          f"(target < {TARGET_GROUPING_SECONDS:.0f} s: "
          f"{'OK' if ok_g else 'MISSED'})")
    print(f"peak RSS of the whole process (getrusage): "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / gib:.2f} GiB")


if __name__ == "__main__":
    main()
