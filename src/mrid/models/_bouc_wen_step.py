"""The compiled step of the Bouc-Wen model (contract: :mod:`mrid.models._stepping`).

The state update is the model's exact kernels: the closed-form Riccati step for n = 2
(:mod:`mrid.models._bouc_wen_kernels`) and the adaptive general-n step
(:mod:`mrid.models._bouc_wen_general`).
"""

from __future__ import annotations

import math

from numba import carray, njit

from ._bouc_wen_general import step_z_general
from ._bouc_wen_kernels import step_z
from ._bouc_wen_runs import GENERAL_N_TOL
from ._stepping import step_cfunc


@njit(cache=True, inline="always")
def saturation(A, beta, gamma, n):
    """(A/(beta+gamma))**(1/n): the bound on |z| from zero (inf without saturation)."""
    if not beta + gamma > 0.0:
        return math.inf
    return math.sqrt(A / (beta + gamma)) if n == 2.0 else (A / (beta + gamma)) ** (1.0 / n)


@njit(cache=True, inline="always")
def bouc_wen_advance(z, dx, A, beta, gamma, n):
    """Seed Eq. 3: z after a displacement increment dx, as ``BoucWen.torque`` steps it.

    The clamp to ``max(|z|, (A/(beta+gamma))**(1/n))`` is the models' guard against
    rounding near the unstable fixed point (exact for gamma >= 0).
    """
    if n == 2.0:
        zn = step_z(z, dx, A, beta, gamma)
    else:
        zn = step_z_general(z, dx, A, beta, gamma, n, GENERAL_N_TOL)
    if gamma >= 0.0:
        bound = max(abs(z), saturation(A, beta, gamma, n))
        zn = min(max(zn, -bound), bound)
    return zn


# BoucWen.step_parameters = ("alpha", "c", "A", "beta", "gamma", "n", "f0"); state (z,)
def _step(sp, qs, qo, x_prev, x, v, dt):
    s = carray(sp, 1)
    ps = carray(qs, 7)
    po = carray(qo, 7)
    s[0] = bouc_wen_advance(s[0], x - x_prev, ps[2], ps[3], ps[4], ps[5])
    return po[1] * v + po[0] * s[0] + po[6]  # c v + alpha z + f0


bouc_wen_step = step_cfunc(_step)
