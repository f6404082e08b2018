"""Numba kernel of the Dahl model's internal variable, stepped exactly.

``dz/dt = sigma*(v - |v|*z)`` gives, along a displacement step of sign s with
``w = s*z`` and path length ``xi``, ``dw/dxi = sigma*(1 - w)``: linear, so
``w(h) = 1 - (1 - w0)*exp(-sigma*h)`` exactly for a displacement linear between
samples, on both sides of w = 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from ._stepping import step_cfunc


@njit(cache=True, nogil=True)
def dahl_z_path_into(out: np.ndarray, x: np.ndarray, sigma: float, z0: float) -> None:
    """Fill ``out`` with z at the samples of the displacement path ``x`` (z[0] = z0)."""
    z = z0
    for i in range(x.shape[0]):
        if i > 0:
            dx = x[i] - x[i - 1]
            if dx != 0.0:
                s = 1.0 if dx > 0.0 else -1.0
                # w = s*z; 1 - w_new = (1 - w)*exp(-sigma*|dx|); expm1 keeps small steps exact
                w = s * z
                w = w - (1.0 - w) * math.expm1(-sigma * abs(dx))
                z = s * w
        out[i] = z


@njit(cache=True, nogil=True)
def dahl_z_tangent_into(out: np.ndarray, dout: np.ndarray, x: np.ndarray, sigma: float,
                        z0: float) -> None:
    """z along ``x`` (as :func:`dahl_z_path_into`) and dz/dsigma into ``dout``.

    From ``w1 = 1 - (1 - w) e``, ``e = exp(-sigma h)``: ``dw1 = e dw + (1 - w) h e dsigma``.
    """
    z = z0
    dz = 0.0
    for i in range(x.shape[0]):
        if i > 0:
            dx = x[i] - x[i - 1]
            if dx != 0.0:
                s = 1.0 if dx > 0.0 else -1.0
                w = s * z
                h = abs(dx)
                em1 = math.expm1(-sigma * h)
                dz = s * ((1.0 + em1) * (s * dz) + (1.0 - w) * h * (1.0 + em1))
                w = w - (1.0 - w) * em1
                z = s * w
        out[i] = z
        dout[i] = dz


# Dahl.step_parameters = ("k", "c", "f_d", "f0", "sigma"); state (z,)
def _dahl(sp, qs, qo, x_prev, x, v, dt):
    s = carray(sp, 1)
    ps = carray(qs, 5)
    po = carray(qo, 5)
    dx = x - x_prev
    if dx != 0.0:
        sg = 1.0 if dx > 0.0 else -1.0
        w = sg * s[0]  # 1 - w_new = (1 - w)*exp(-sigma*|dx|), exactly (Dahl's kernel)
        s[0] = sg * (w - (1.0 - w) * math.expm1(-ps[4] * abs(dx)))
    return po[2] * s[0] + po[0] * x + po[1] * v + po[3]


dahl_step = step_cfunc(_dahl)
