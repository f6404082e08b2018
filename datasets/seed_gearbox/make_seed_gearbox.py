"""Regenerate the bundled seed-gearbox loops, bit for bit.

"A device with Table 1's parameters": loops synthesised from Table 1 of the seed
(Bouc-Wen, seed Eq. 2-3, n = 2) with mrid's default 'text-order' reading of the
unlabelled constants (A = 4.9999, beta = 26882.807, gamma = 1), in SI (rad, N*m).

Test conditions: displacement 10 deg * sin(2 pi 1 Hz t) of the output shaft,
sampled at 1 kHz for 5 cycles (t = 0 ... 4.999 s, the first cycle is the
transient from z0 = 0), at each of Table 1's 7 currents; torque
T = c(I) * v + alpha(I) * z with the exact n = 2 step of z; Gaussian noise of std
1% of each record's noise-free peak |torque| added to the torque only (one
numpy Generator, seed 20230, records in Table 1 order).  The velocity column is
the imposed (noise-free) velocity.

Usage::

    python datasets/seed_gearbox/make_seed_gearbox.py [--out DIR]

writes ``seed_gearbox.csv`` and ``seed_gearbox.h5`` into ``src/mrid/data/`` (the
package data) unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from mrid.loops import LoopRecord, RecordSet, write_csv, write_hdf5
from mrid.models._bouc_wen_kernels import z_path
from mrid.seed import DEFAULT_READING, TABLE1_ALPHA, TABLE1_C, TABLE1_CURRENT, table1_constants

SEED = 20230
AMPLITUDE = math.radians(10.0)  # [rad]
FREQUENCY = 1.0  # [Hz]
SAMPLING = 1000.0  # [Hz]
CYCLES = 5
NOISE = 0.01  # std as a fraction of the record's peak |torque|
READING = DEFAULT_READING
HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE.parents[1] / "src" / "mrid" / "data"


def synthesise() -> RecordSet:
    """The seven records, in Table 1 order."""
    A, beta, gamma = table1_constants(READING)
    rng = np.random.default_rng(SEED)
    n = int(round(CYCLES * SAMPLING / FREQUENCY))
    t = np.arange(n) / SAMPLING
    omega = 2.0 * math.pi * FREQUENCY
    x = AMPLITUDE * np.sin(omega * t)
    v = AMPLITUDE * omega * np.cos(omega * t)
    z = z_path(x, A, beta, gamma, 0.0)
    records = []
    for current, alpha, c in zip(TABLE1_CURRENT, TABLE1_ALPHA, TABLE1_C, strict=True):
        torque = c * v + alpha * z
        noisy = torque + rng.normal(0.0, NOISE * float(np.max(np.abs(torque))), n)
        records.append(LoopRecord(
            time=t, displacement=x, load=noisy, velocity=v, current=float(current),
            kind="rotary", test=f"seed_{current:.1f}A",
            metadata={"dataset": "seed_gearbox", "reading": READING,
                      "alpha": float(alpha), "c": float(c), "A": A, "beta": beta,
                      "gamma": gamma}))
    return RecordSet(records, metadata={"source": "seed_gearbox"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    args = parser.parse_args()
    records = synthesise()
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(records, args.out / "seed_gearbox.csv")
    write_hdf5(records, args.out / "seed_gearbox.h5", attrs={
        "dataset": "seed_gearbox",
        "description": "A device with Table 1's parameters (seed Eq. 2-3, 'text-order' "
                       "reading); not a reconstruction of the seed's Fig. 3",
        "conditions": "x = 10 deg sin(2 pi 1 Hz t), 1 kHz, 5 cycles (first = transient), "
                      "z0 = 0, Gaussian torque noise std 1% of peak |torque|, rng seed 20230",
        "generator": "datasets/seed_gearbox/make_seed_gearbox.py"})
    print(f"wrote {args.out / 'seed_gearbox.csv'} and {args.out / 'seed_gearbox.h5'}")


if __name__ == "__main__":
    main()
