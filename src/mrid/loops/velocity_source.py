"""Whether a file's velocity channel was measured or computed from its displacement.

Rig software often writes a velocity column that is a finite difference of the
displacement.  Such a channel adds no information (and carries the difference's
noise and half-sample lag); reports then call it "derived", not "measured".
"""

from __future__ import annotations

import numpy as np

#: a velocity within this relative RMS of a difference of displacement is that difference
#: (files round to 6-7 significant digits; a measured channel differs by its noise, percent)
DERIVED_TOLERANCE = 1e-4


def velocity_derivation(time: np.ndarray, displacement: np.ndarray, velocity: np.ndarray | None) -> str | None:
    """``"backward difference"``, ``"forward difference"`` or ``"central difference"`` when
    ``velocity`` [rad/s or m/s] is that difference of ``displacement`` [rad or m] over
    ``time`` [s] (relative RMS mismatch at most :data:`DERIVED_TOLERANCE`); None otherwise
    (measured, or no velocity)."""
    if velocity is None or time.shape[0] < 4:
        return None
    v = np.asarray(velocity, dtype=float)
    scale = float(np.sqrt(np.mean(v * v)))
    if scale == 0.0:
        return None
    slope = np.diff(displacement) / np.diff(time)
    candidates = {"backward difference": (v[1:], slope), "forward difference": (v[:-1], slope),
                  "central difference": (v, np.gradient(displacement, time))}
    for name, (measured, derived) in candidates.items():
        if float(np.sqrt(np.mean((measured - derived) ** 2))) <= DERIVED_TOLERANCE * scale:
            return name
    return None


def velocity_label(record) -> str:
    """``"measured"``, ``"derived (backward difference)"`` or ``"derived"`` (no channel: mrid differentiates)."""
    if record.velocity is None:
        return "derived"
    how = velocity_derivation(record.time, record.displacement, record.velocity)
    return "measured" if how is None else f"derived ({how} of displacement, in the file)"
