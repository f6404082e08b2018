"""A synthetic damper test set shaped like a 100 Hz lab's (issue 25): 38 sine tests of
15-30 s at 0.5-1.5 Hz and 4-40 mm, sampled at 100 Hz, at five currents.

The loads come from :class:`mrid.models.Spencer` with the UTFSM damper's magnitudes (a
few kN, a yield displacement of a few mm) and 1 % noise, so both the Spencer and the
Bouc-Wen fit meet a realistic problem.  ``make_lab100hz()`` is deterministic (seeded).
"""

from __future__ import annotations

import numpy as np

from mrid.loops import LoopRecord, RecordSet
from mrid.models import Spencer

#: current [A] -> (alpha [N/m], c0 [N*s/m], c1 [N*s/m]) of the synthetic device
DEVICE = {0.0: (4.8e5, 1000.0, 1.6e4), 0.25: (1.2e6, 2600.0, 4.6e4), 0.5: (2.2e6, 5000.0, 8.3e4),
          0.75: (3.2e6, 6000.0, 1.1e5), 1.0: (4.0e6, 7100.0, 1.35e5)}
SHARED = {"k0": 1e3, "k1": 2e3, "x0": 0.01, "A": 1.0, "beta": 2e4, "gamma": 4e4, "n": 2.0}


def make_lab100hz(n_tests: int = 38, fs: float = 100.0, seed: int = 0, noise: float = 0.01) -> RecordSet:
    """The synthetic 100 Hz test set [m], [N], [A]."""
    rng = np.random.default_rng(seed)
    currents = sorted(DEVICE)
    recs = []
    for k in range(n_tests):
        current = currents[k % len(currents)]
        alpha, c0, c1 = DEVICE[current]
        duration = float(rng.uniform(15.0, 30.0))
        freq = float(rng.uniform(0.5, 1.5))
        amp = float(rng.uniform(0.004, 0.040))
        t = np.arange(0.0, duration, 1.0 / fs)
        x = amp * np.sin(2.0 * np.pi * freq * t)
        m = Spencer(alpha=alpha, c0=c0, c1=c1, **SHARED)
        y = m.torque(t, x)
        y = y + rng.normal(0.0, noise * float(np.max(np.abs(y))), y.size)
        recs.append(LoopRecord(t, x, y, current, kind="linear", test=f"lab{k:02d}", frequency=freq))
    return RecordSet(recs, {"source": "synthetic 100 Hz lab"})
