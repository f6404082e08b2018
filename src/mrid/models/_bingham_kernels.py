"""The compiled step of the bingham model (contract: :mod:`mrid.models._stepping`); it has no state."""

from __future__ import annotations

import math

from numba import carray

from ._stepping import step_cfunc


# Bingham.step_parameters = ("f_c", "c0", "f0", "v_smooth"); no state
def _bingham(sp, qs, qo, x_prev, x, v, dt):
    p = carray(qo, 4)
    if p[3] > 0.0:
        sgn = math.tanh(v / p[3])
    else:
        sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    return p[0] * sgn + p[1] * v + p[2]


bingham_step = step_cfunc(_bingham)
