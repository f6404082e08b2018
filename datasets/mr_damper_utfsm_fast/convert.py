"""Build the UTFSM damper's fast sine tests (126 mm/s) from windows of its raw DAQ files.

The 30 bundled UTFSM tests reach at most 88 mm/s.  The same thesis ran two faster sine
tests, 5 mm at 4 Hz and 10 mm at 2 Hz (2 pi A f = 126 mm/s nominal), at the same five
currents, and kept them out of its fit.  The public source stores them only as raw DAQ
voltages (``ME5mm4Hz.txt``, ``ME10mm2Hz.txt``: 1 kHz, CHANNEL0 displacement, CHANNEL1
force, five tests in a row).  ``raw/`` here holds one window of consecutive samples from
the steady middle of each of the ten tests, copied from those files as they are
(``sample,ch0,ch1`` in volts; README.md says how).

This script applies the processing the author applied to the 30 training tests
(``Preprocesamiento-sinusoidales/sincronize.m``, described in datasets/mr_damper_utfsm),
so the fast tests are on the same footing:

1. scale: displacement = 10 mm/V, force = 980.665 N/V (100 kgf/V);
2. a causal moving average over a tenth of the period on both channels
   (``round(1 / (10 Ts f))`` samples: 25 at 4 Hz, 50 at 2 Hz);
3. keep whole cycles after the filter has filled, remove the mean of both channels;
4. velocity = diff(displacement) / Ts, time restarted at 0.

Each window is checked first: sample numbers consecutive, every value a number, and no
isolated spike (a sample far off the local trend of its neighbours, the mark of a
mistyped digit).  Usage::

    python datasets/mr_damper_utfsm_fast/convert.py [--out DIR]

Writes ``mr_damper_utfsm_fast.h5`` (mrid HDF5 layout, SI) into ``src/mrid/data/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mrid.loops import LoopRecord, RecordSet, write_hdf5

HERE = Path(__file__).resolve().parent
RAW = HERE / "raw"
DEFAULT_OUT = HERE.parents[1] / "src" / "mrid" / "data"

TS = 1e-3                    #: DAQ sample interval [s] (1 kHz, the files' header)
MM_PER_VOLT = 10.0           #: displacement channel scale [mm/V] (author's sincronize.m)
NEWTON_PER_VOLT = 980.665    #: force channel scale [N/V]: 100 kgf per volt
CURRENTS = (0.0, 0.25, 0.5, 0.75, 1.0)   #: coil current of segments 1-5 [A], in recording order
#: raw file stem -> (nominal amplitude [m], nominal frequency [Hz])
TESTS = {"ME5mm4Hz": (0.005, 4.0), "ME10mm2Hz": (0.010, 2.0)}
SPIKE_LIMIT = 12.0           #: a sample this many robust deviations off its neighbours' trend is refused

PROVENANCE = {
    "dataset": "mr_damper_utfsm_fast",
    "description": "UTFSM MR damper (2022), sine tests at 126 mm/s nominal peak velocity (5 mm @ 4 Hz, "
                   "10 mm @ 2 Hz), held out of the thesis' fit; windows of the raw DAQ files processed "
                   "as the author processed the 30 training tests",
    "source_repository": "https://github.com/DanielMaurelE/vRTHS_AMBC_MRdamper",
    "source_commit": "5b174646f17316f63c8c95a12048178030094a0d",
    "source_folder": "Cap7_ModeloMR/BoucWen Ajuste 2/Preprocesamiento-sinusoidales/Datos_crudos/",
    "licence": "MIT, copyright (c) 2022 mequiroz (see mr_damper_utfsm.LICENSE)",
    "converter": "datasets/mr_damper_utfsm_fast/convert.py",
}


def read_window(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample numbers and the two channels [V] of one raw window, checked.

    Duplicated sample numbers (page overlaps) must carry identical values and are kept
    once; the samples left must be consecutive.
    """
    rows: dict[int, tuple[float, float]] = {}
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        fields = line.split(",")
        try:
            sample, ch0, ch1 = int(fields[0]), float(fields[1]), float(fields[2])
        except (ValueError, IndexError):
            raise ValueError(f"{path.name}:{lineno}: not 'sample,ch0,ch1': {line!r}") from None
        if not (np.isfinite(ch0) and np.isfinite(ch1)):
            raise ValueError(f"{path.name}:{lineno}: non-finite value in {line!r}")
        if sample in rows and rows[sample] != (ch0, ch1):
            raise ValueError(f"{path.name}:{lineno}: sample {sample} given twice with different values")
        rows[sample] = (ch0, ch1)
    samples = np.array(sorted(rows))
    gaps = np.flatnonzero(np.diff(samples) != 1)
    if gaps.size:
        raise ValueError(f"{path.name}: samples not consecutive after {samples[gaps[0]]} "
                         f"(next is {samples[gaps[0] + 1]})")
    values = np.array([rows[s] for s in samples])
    return samples, values[:, 0], values[:, 1]


def spikes(signal: np.ndarray) -> np.ndarray:
    """Indices of isolated outliers: a sample far from the cubic through its 4 neighbours.

    The interpolant from samples k-2, k-1, k+1, k+2 predicts a smooth signal to a small
    fraction of the quantisation step; a mistyped digit stands out by many robust
    standard deviations (median absolute deviation of the prediction errors).
    """
    s = np.asarray(signal, float)
    pred = (-s[:-4] + 4 * s[1:-3] + 4 * s[3:-1] - s[4:]) / 6.0
    err = s[2:-2] - pred
    mad = float(np.median(np.abs(err - np.median(err)))) or float(np.std(err)) or 1.0
    return np.flatnonzero(np.abs(err) > SPIKE_LIMIT * 1.4826 * mad) + 2


def filter_width(frequency: float) -> float:
    """The author's moving-average width [s]: ``round(1 / (10 Ts f))`` samples."""
    return round(1.0 / (10 * TS * frequency)) * TS


def process(samples: np.ndarray, ch0: np.ndarray, ch1: np.ndarray, frequency: float):
    """The author's processing of a window: time [s], displacement [m], velocity [m/s], force [N]."""
    x_mm, force = ch0 * MM_PER_VOLT, ch1 * NEWTON_PER_VOLT
    width = round(filter_width(frequency) / TS)
    kernel = np.full(width, 1.0 / width)
    # causal moving average, kept only where the window is full (as MATLAB's filter after its fill)
    x_f = np.convolve(x_mm, kernel, mode="valid")
    f_f = np.convolve(force, kernel, mode="valid")
    period = round(1.0 / (TS * frequency))
    n_keep = (x_f.size - 1) // period * period + 1   # whole cycles, plus the sample diff() eats
    if n_keep < 3 * period:
        raise ValueError(f"window of {samples.size} samples leaves under 3 cycles at {frequency:g} Hz")
    x_f, f_f = x_f[:n_keep], f_f[:n_keep]
    x_f = x_f - x_f[1:].mean()
    f_f = f_f - f_f[1:].mean()
    v = np.diff(x_f) / TS
    t = np.arange(n_keep - 1) * TS
    return t, x_f[1:] * 1e-3, v * 1e-3, f_f[1:]


def build_records(raw: Path = RAW) -> RecordSet:
    """The ten fast records (two excitations x five currents), in SI."""
    records = []
    for stem, (amplitude, frequency) in TESTS.items():
        for k, current in enumerate(CURRENTS, 1):
            path = raw / f"{stem}_seg{k}.csv"
            samples, ch0, ch1 = read_window(path)
            for name, ch in (("ch0", ch0), ("ch1", ch1)):
                bad = spikes(ch)
                if bad.size:
                    raise ValueError(f"{path.name}: {name} spikes at samples {samples[bad][:5].tolist()}")
            t, x, v, f = process(samples, ch0, ch1, frequency)
            test = f"{stem[2:]}{str(current).rstrip('0').rstrip('.').replace('.', 'x') or '0'}A"
            records.append(LoopRecord(t, x, f, current, kind="linear", velocity=v, test=test,
                                      frequency=frequency, amplitude=amplitude,
                                      metadata={"source": f"{stem}.txt", "raw_samples": f"{samples[0]}-{samples[-1]}",
                                                "moving_average": f"{filter_width(frequency):.6g}s"}))
    return RecordSet(records)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    try:
        records = build_records()
    except (OSError, ValueError) as exc:
        print(f"convert: {exc}", file=sys.stderr)
        return 2
    target = args.out / "mr_damper_utfsm_fast.h5"
    write_hdf5(records, target, compression="gzip", compression_opts=9, attrs=PROVENANCE)
    for r in records:
        v_peak = np.max(np.abs(r.velocity)) * 1e3
        print(f"{r.test:12s} {r.current:5.2f} A  {r.time.size:5d} samples  x {np.ptp(r.displacement) * 500:5.2f} mm"
              f"  v_peak {v_peak:6.1f} mm/s  F {np.min(r.load):8.1f}..{np.max(r.load):7.1f} N")
    print(f"wrote {target} ({len(records)} records, {target.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
