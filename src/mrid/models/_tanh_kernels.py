"""The compiled step of the tanh model (contract: :mod:`mrid.models._stepping`); it has no state."""

from __future__ import annotations

import math

from numba import carray

from ._stepping import step_cfunc


# HyperbolicTangent.step_parameters = ("c", "k", "alpha", "beta", "delta", "f0"); no state
def _tanh(sp, qs, qo, x_prev, x, v, dt):
    p = carray(qo, 6)
    sx = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
    return p[0] * v + p[1] * x + p[2] * math.tanh(p[3] * v + p[4] * sx) + p[5]


tanh_step = step_cfunc(_tanh)
