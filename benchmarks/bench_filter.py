"""The measurement filter's price and worth (issue 11): UTFSM fits with the model's output
filtered as the data were, against the same fits unfiltered, interleaved in one process.

Run: ``python benchmarks/bench_filter.py [--repeats N]`` (about half a minute per repeat).

For Bouc-Wen and Spencer (200 samples per cycle, one local search) on the 30 UTFSM
tests it prints, per setting, the fit time (best and median of ``--repeats``), the
training NRMSE and the mean RMSE/max|F| on the ten 126 mm/s tests no fit sees
(``mrid.datasets.load_utfsm_fast``).  Baseline: ``moving_average=None`` (release 1:
the records' declared filter ignored); mrid: ``"auto"`` (the filter the records
declare).  The time ratio is mrid / baseline.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)

    import numpy as np

    from mrid.datasets import load_utfsm, load_utfsm_fast
    from mrid.envelope import EnvelopeWarning
    from mrid.fitting import fit_global, predict

    records, fast = load_utfsm(), load_utfsm_fast()
    fit_global(records.select(tests=[records[0].test]), "spencer")  # load the numba kernels first
    out: dict[str, float] = {}
    for model, opts in (("bouc-wen", {}), ("spencer", {"samples_per_cycle": 200, "n_starts": 1})):
        times: dict[str, list[float]] = {"baseline": [], "mrid": []}
        scores: dict[str, tuple[float, float]] = {}
        for _ in range(args.repeats):
            for name, ma in (("baseline", None), ("mrid", "auto")):  # interleaved: same machine state
                t0 = time.perf_counter()
                fit = fit_global(records, model, moving_average=ma, **opts)
                times[name].append(time.perf_counter() - t0)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", EnvelopeWarning)  # 1.3x the fitted velocity: known
                    unseen = predict(fit.table(), fast, moving_average=ma)
                scores[name] = (fit.nrmse, float(np.mean([r.rmse_over_max for r in unseen.records])))
        for name in ("baseline", "mrid"):
            best, median = min(times[name]), statistics.median(times[name])
            print(f"{model:9s} {name:8s} fit best {best:6.2f} s  median {median:6.2f} s  "
                  f"train NRMSE {scores[name][0]:.4%}  unseen 126 mm/s RMSE/max {scores[name][1]:.4%}")
            out[f"{model}_{name}_s"] = best
        ratio = min(times["mrid"]) / min(times["baseline"])
        print(f"{model:9s} time ratio mrid/baseline {ratio:.2f}")
        out[f"{model}_ratio"] = ratio
    return out


if __name__ == "__main__":
    main()
