"""Run every mrid benchmark and print each figure next to its straightforward baseline.

Run: ``python benchmarks/run_all.py`` (quick sizes, a few minutes on a loaded
2-core machine) or ``python benchmarks/run_all.py --full`` (full sizes: the 10M-row
CSV, every baseline current, three repeats of the 1e6-sample fit).
``python benchmarks/run_all.py --quick`` prints issue 25's figures instead, each with the
reference it is measured against in the same run (``bench_models.py --quick``,
``bench_targets.py --quick``, ``bench_batch.py --quick --only fleet``).

Each script runs in its own subprocess, unchanged, and measures mrid and its
baseline in that same process:

=================  ===========================================  ==========================================
script             mrid                                         baseline
=================  ===========================================  ==========================================
bench_models.py    Bouc-Wen exact n = 2 step [ns/sample]        scipy ``solve_ivp`` (RK45, Radau) on Eq. 3
bench_fit.py       ``fit_global`` on 7 currents x 4 cycles [s]  lmfit ``least_squares`` around ``solve_ivp``
bench_validation   closed-loop step, numba kernel [ms]          scipy ``solve_ivp`` (RK45) on Eq. 4-8
bench_loading.py   ``read_loops`` on a large CSV [s]            ``pandas.read_csv`` (C engine, parse only)
=================  ===========================================  ==========================================

The summary's ratio is baseline / mrid (how many times faster mrid is; for loading,
below 1 means mrid's validated read is slower than a bare parse).  ``--only`` runs a
subset, ``--show-output`` prints each script's own report as well.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK_ROWS = 1_000_000


@dataclass
class Figure:
    """One summary line: what, mrid's value, the baseline's, and baseline / mrid."""

    script: str
    what: str
    mrid: float | None
    baseline: float | None
    unit: str
    note: str = ""

    @property
    def ratio(self) -> float | None:
        if self.mrid is None or self.baseline is None or self.mrid == 0:
            return None
        return self.baseline / self.mrid


def _float(pattern: str, text: str, group: int = 1) -> float | None:
    m = re.search(pattern, text)
    return float(m.group(group).replace(",", "")) if m else None


# ---- per-script parsers (they read the scripts' printed reports) -------------------------------
def parse_models(out: str, _: dict | None) -> list[Figure]:
    mrid_ns = _float(r"mrid exact step:\s*([\d.]+) ns/sample", out)
    figs = []
    for method in ("RK45", "Radau"):
        base = _float(rf"solve_ivp {method}\s*\(rtol 1e-8, \d+ samples\):\s*([\d.]+) ns/sample", out)
        figs.append(Figure("models", f"Bouc-Wen evaluation vs solve_ivp {method}", mrid_ns, base, "ns/sample"))
    rate = _float(r"10,000,000 samples, sinusoid\s*:\s*[\d.]+ ms\s*\(\s*([\d.]+) Msamples/s\)", out)
    if rate is not None:
        figs.append(Figure("models", "Bouc-Wen throughput, 1e7 samples", rate, None, "Msamples/s",
                           "no baseline at this size"))
    return figs


def parse_fit(out: str, js: dict | None) -> list[Figure]:
    if js is None:
        return [Figure("fit", "fit_global vs lmfit + solve_ivp", None, None, "s", "no JSON written")]
    m, b = js["mrid"], js["baseline"]
    note = "baseline on 2 currents x 7/2" if b.get("scaled") else ""
    q = m["quality"]
    figs = [Figure("fit", "global fit, 7 currents x 4 cycles (median)", m["time_s"]["median"], b["time_7_s"], "s",
                   note),
            Figure("fit", "NRMSE: mrid fit vs baseline (worst current)", q["nrmse_fit"], b["nrmse_max"], "1",
                   f"noise floor {q['nrmse_true']:.4f}")]
    s = js.get("scale")
    if s:
        figs.append(Figure("fit", f"scale: {s['n_samples']:.2g} samples (median)", s["time_s"]["median"], None, "s",
                           f"peak RSS {s['rss_peak_mb']:.0f} MB"))
    return figs


def parse_validation(out: str, _: dict | None) -> list[Figure]:
    m = re.search(r"first ([\d.]+) s of the step: solve_ivp \(RK45\) ([\d.]+) s.*?mrid ([\d.]+) ms", out)
    figs = []
    if m:
        figs.append(Figure("validation", f"closed-loop step, first {m.group(1)} s", float(m.group(3)) * 1e-3,
                           float(m.group(2)), "s"))
    else:
        figs.append(Figure("validation", "closed-loop step", None, None, "s", "not found in output"))
    one = _float(r"one 5 s case \(10 kHz, [\d ]+ samples kept\):\s*([\d.]+) ms", out)
    sweep = _float(r"1000-case sweep \(5 s each\):\s*([\d.]+) s", out)
    if one is not None:
        figs.append(Figure("validation", "one 5 s case at 10 kHz", one * 1e-3, None, "s"))
    if sweep is not None:
        figs.append(Figure("validation", "1000-case sweep (5 s each)", sweep, None, "s"))
    return figs


def parse_loading(out: str, _: dict | None) -> list[Figure]:
    rows = _float(r"wrote ([\d,]+) rows", out)
    t_mrid = _float(r"read_loops\s*:\s*([\d.]+) s", out)
    t_pd = _float(r"pandas C engine\s*:\s*([\d.]+) s", out)
    rss_mrid = _float(r"read_loops\s*:.*?peak RSS ([\d.]+) GiB", out)
    rss_pd = _float(r"pandas C engine\s*:.*?peak RSS ([\d.]+) GiB", out)
    label = f"{rows:,.0f}-row CSV" if rows else "CSV"
    return [Figure("loading", f"read {label}", t_mrid, t_pd, "s"),
            Figure("loading", f"peak RSS reading {label}", rss_mrid, rss_pd, "GiB")]


def parse_models_quick(out: str, _: dict | None) -> list[Figure]:
    m = re.search(r"BoucWen\.torque \((\w+) path\)\s+([\d.]+) ms, "
                  r"reference compiled kernel \((.*?)\)\s+([\d.]+) ms", out)
    if not m:
        return [Figure("models", "1e6-sample BoucWen.torque vs reference kernel", None, None, "ms", "not found")]
    return [Figure("models", f"1e6-sample BoucWen.torque ({m.group(1)} path) vs reference compiled kernel",
                   float(m.group(2)), float(m.group(4)), "ms", "target: mrid <= 0.4x the reference")]


def parse_targets(out: str, _: dict | None) -> list[Figure]:
    figs = []
    load = _float(r"load ([\d.]+)", out)
    m = re.search(r"import mrid: ([\d.]+) s wall, python -c pass ([\d.]+) s", out)
    if m:
        figs.append(Figure("targets", "import mrid (process) vs python -c pass", float(m.group(1)),
                           float(m.group(2)), "s", "target: difference <= 0.25 s"))
    m = re.search(r"warm ([\d.]+) s wall .*? cold ([\d.]+) s; reference: numpy \+ scipy.optimize imports ([\d.]+) s",
                  out)
    if m:
        figs.append(Figure("targets", "mrid fit seed (warm process) vs numpy+scipy.optimize imports",
                           float(m.group(1)), float(m.group(3)), "s", "target 1.0 s quiet"))
        figs.append(Figure("targets", "mrid fit seed (empty numba cache) vs the same imports", float(m.group(2)),
                           float(m.group(3)), "s", "target 3 s quiet"))
    for m in re.finditer(r"(\S+) fit, ([^:]+?): ([\d.]+) s wall \(([\d.]+) s CPU, target ([\d.]+) s\); reference "
                         r"\(([^)]+)\) ([\d.]+) s .*?cost ([\d.e+-]+), ([+-][\d.e+-]+) relative", out):
        figs.append(Figure("targets", f"{m.group(1)} fit, {m.group(2)} vs {m.group(6)}", float(m.group(3)),
                           float(m.group(7)), "s", f"target {m.group(5)} s; cost {m.group(9)} vs reference"))
    if load is not None and figs:
        figs[-1].note += f"; load {load:.1f} at start"
    return figs


def parse_batch(out: str, _: dict | None) -> list[Figure]:
    w1 = _float(r"13 devices, 1 worker\(s\):\s+([\d.]+) s", out)
    w2 = _float(r"13 devices, 2 worker\(s\):\s+([\d.]+) s", out)
    m = re.search(r"load average ([\d.]+) before, ([\d.]+) between, ([\d.]+) after", out)
    note = "target: 2 workers <= 0.65x 1 worker"
    if m:
        note += f"; load {m.group(1)}/{m.group(2)}/{m.group(3)}"
    return [Figure("batch", "batch of 13 devices, 2 workers vs 1 worker", w2, w1, "s", note)]


@dataclass
class Bench:
    name: str
    script: str
    args: Callable[[argparse.Namespace, Path], list[str]]
    parse: Callable[[str, dict | None], list[Figure]]
    json_out: bool = False


#: ``--quick``: every figure of issue 25 with its reference (a few minutes on a quiet machine)
QUICK_BENCHES = [
    Bench("models", "bench_models.py", lambda a, tmp: ["--quick"], parse_models_quick),
    Bench("targets", "bench_targets.py", lambda a, tmp: ["--quick"], parse_targets),
    Bench("batch", "bench_batch.py", lambda a, tmp: ["--quick", "--only", "fleet"], parse_batch),
]

BENCHES = [
    Bench("models", "bench_models.py", lambda a, tmp: [], parse_models),
    Bench("fit", "bench_fit.py",
          lambda a, tmp: ([] if a.full else ["--quick"]) + ["--json", str(tmp / "fit.json")], parse_fit, True),
    Bench("validation", "bench_validation.py", lambda a, tmp: [], parse_validation),
    Bench("loading", "bench_loading.py", lambda a, tmp: [] if a.full else ["--rows", str(QUICK_ROWS)],
          parse_loading),
]


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"


def summary_table(figures: list[Figure]) -> str:
    """The aligned summary: script, figure, mrid, baseline, unit, ratio, note."""
    head = ("bench", "figure", "mrid", "baseline", "unit", "baseline/mrid", "note")
    rows = [(f.script, f.what, _fmt(f.mrid), _fmt(f.baseline), f.unit,
             "-" if f.ratio is None else f"{f.ratio:.3g}x", f.note) for f in figures]
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(wi) for h, wi in zip(head, w, strict=True)).rstrip(),
             "-" * (sum(w) + 2 * (len(w) - 1))]
    lines += ["  ".join(c.ljust(wi) for c, wi in zip(r, w, strict=True)).rstrip() for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="full sizes (10M-row CSV, every baseline current)")
    ap.add_argument("--quick", action="store_true", help="issue 25's figures, each with its reference")
    ap.add_argument("--only", metavar="NAMES", help="comma-separated subset of: "
                    + ", ".join(b.name for b in BENCHES))
    ap.add_argument("--show-output", action="store_true", help="also print each script's own report")
    args = ap.parse_args(argv)
    benches = QUICK_BENCHES if args.quick else BENCHES
    chosen = benches
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        unknown = sorted(set(names) - {b.name for b in benches})
        if unknown:
            ap.error(f"unknown benchmark(s): {', '.join(unknown)}")
        chosen = [b for b in benches if b.name in names]
    figures: list[Figure] = []
    failed = []
    with tempfile.TemporaryDirectory(prefix="mrid-bench-") as tmp_dir:
        tmp = Path(tmp_dir)
        for b in chosen:
            path = HERE / b.script
            if not path.exists():
                print(f"[{b.name}] {b.script} not found: skipped", flush=True)
                failed.append(b.name)
                continue
            cmd = [sys.executable, str(path), *b.args(args, tmp)]
            print(f"[{b.name}] {' '.join(cmd[1:])} ...", flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, cwd=HERE.parent,
                                  env={**os.environ, "PYTHONUNBUFFERED": "1"})
            elapsed = time.perf_counter() - t0
            print(f"[{b.name}] finished in {elapsed:.0f} s (exit {proc.returncode})", flush=True)
            if args.show_output or proc.returncode != 0:
                print("\n".join("    " + line for line in proc.stdout.splitlines()))
            if proc.returncode != 0:
                print("\n".join("    " + line for line in proc.stderr.splitlines()[-15:]))
                failed.append(b.name)
                continue
            js = None
            if b.json_out and (tmp / "fit.json").exists():
                js = json.loads((tmp / "fit.json").read_text())
            figures += b.parse(proc.stdout, js)
    print()
    print(f"mrid benchmarks ({'issue 25 figures' if args.quick else 'full' if args.full else 'quick'} sizes; "
          f"ratio = baseline / mrid, both measured in the same run; load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores)")
    print(summary_table(figures))
    if failed:
        print(f"\nfailed or missing: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
