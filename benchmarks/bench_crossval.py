"""Cross-validation benchmark (issue 11: "mrid cv on the 30 UTFSM tests with Bouc-Wen under 30 s").

Run: ``python benchmarks/bench_crossval.py [--repeats N] [--by test|record|current]``
(about half a minute per repeat on a loaded 2-core machine).

Measured in this process, after a warm-up fit (numba load/compile is reported
separately):

* baseline: one :func:`mrid.fit_global` of Bouc-Wen on all 30 UTFSM tests [s];
* mrid: :func:`mrid.crossval.cross_validate` leave-one-excitation-out (6 folds, each
  a ``fit_global`` on 25 tests plus a ``predict`` of 5) [s], best and median of
  ``--repeats``; the ratio CV / one fit (the folds' fits are smaller than the full
  one, so a ratio below the fold count means the folds cost less than refits of
  everything);
* the CLI: ``mrid -q cv <utfsm> --model bouc-wen`` in a fresh interpreter (imports,
  reading the HDF5 file and numba loading included) [s], against the 30 s target.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

TARGET_S = 30.0


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--by", default="test", choices=["test", "record", "current"])
    args = parser.parse_args(argv)

    from mrid.crossval import cross_validate
    from mrid.datasets import load_utfsm, utfsm_path
    from mrid.fitting import fit_global

    records = load_utfsm()
    t0 = time.perf_counter()
    fit_global(records, "bouc-wen")
    warm_up = time.perf_counter() - t0
    fits, cvs, folds = [], [], 0
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        fit_global(records, "bouc-wen")
        fits.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        result = cross_validate(records, "bouc-wen", by=args.by)
        cvs.append(time.perf_counter() - t0)
        folds = len(result.folds)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from mrid.cli import main; main()", "-q", "cv", str(utfsm_path()),
                    "--model", "bouc-wen", "--by", args.by], check=True, capture_output=True)
    cli = time.perf_counter() - t0
    out = {"warm_up_s": warm_up, "fit_best_s": min(fits), "cv_best_s": min(cvs),
           "cv_median_s": statistics.median(cvs), "folds": folds, "ratio_cv_over_fit": min(cvs) / min(fits),
           "cli_cv_s": cli, "target_s": TARGET_S}
    what = "excitation (all its currents)" if args.by == "test" else args.by
    print(f"Bouc-Wen on the 30 UTFSM tests, leave one {what} out ({folds} folds)")
    print(f"  first fit (numba load/compile included)  {warm_up:8.2f} s")
    print(f"  baseline: one fit on all 30 tests        {min(fits):8.2f} s")
    print(f"  mrid.crossval.cross_validate             {min(cvs):8.2f} s (median {statistics.median(cvs):.2f} s)")
    print(f"  ratio CV / one fit                       {min(cvs) / min(fits):8.2f}")
    print(f"  mrid -q cv (fresh process)               {cli:8.2f} s (target < {TARGET_S:g} s: "
          f"{'met' if cli < TARGET_S else 'NOT met'})")
    return out


if __name__ == "__main__":
    main()
