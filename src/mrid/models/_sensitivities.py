"""Exact design sensitivities: the derivatives of ``(offset, basis)`` of a model's
``design`` with respect to its nonlinear parameters, from the tangent kernels.

Contract (read by :mod:`mrid.fitting.jacobian`): a model class may define

    design_sensitivities(time, displacement, velocity, wrt, *, state0=None, **nonlinear)
        -> (offset [N], basis [N, m], d_offset [N, K], d_basis [N, m, K])

with ``K = len(wrt)`` (names of nonlinear parameters) and ``m = len(model.linear)``,
the derivatives being those of the discrete solution the model evaluates (so a fit's
Jacobian is exact for the residual it minimises).  It raises ``NotImplementedError``
for a case it does not cover (the fit then differentiates that record numerically).
The functions below take validated SI arrays and a full parameter dict.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _unsupported(model: str, wrt: Sequence[str], known: Sequence[str]) -> None:
    unknown = [w for w in wrt if w not in known]
    if unknown:
        raise NotImplementedError(f"{model}: no exact sensitivity for {', '.join(unknown)}")


def bouc_wen_sensitivities(x: np.ndarray, v: np.ndarray, z0: float, p: dict,
                           wrt: Sequence[str], tol: float):
    """Basis ``[v, z, 1]`` (the last column carries the load offset f0) and its
    derivatives with respect to A, beta, gamma, n; also the number of samples whose
    general-n step hit the integrator's step-size floor or iteration cap.

    n = 2: the exact step's tangent (:func:`~mrid.models._bouc_wen_kernels.z_path_tangent_into`),
    and for d/dn the general-n tangent at n = 2 (the design takes the general-n kernel
    on either side of n = 2, which agrees with the exact step to the tolerance ``tol``);
    other n: the tangent of the general-n kernel
    (:func:`~mrid.models._bouc_wen_general_tangent.z_path_general_tangent_into`).
    """
    from ._bouc_wen_general_tangent import SENSITIVITY_PARAMETERS as GENERAL
    from ._bouc_wen_general_tangent import z_path_general_tangent_into

    _unsupported("bouc-wen", wrt, GENERAL)
    N = x.shape[0]
    z = np.empty(N)
    dz = np.empty((N, 4))
    flagged = 0
    if p["n"] != 2.0 or "n" in wrt:
        flagged = z_path_general_tangent_into(z, dz, x, p["A"], p["beta"], p["gamma"], p["n"],
                                              z0, tol)
    if p["n"] == 2.0:
        from ._bouc_wen_kernels import z_path_tangent_into

        dz_exact = np.empty((N, 3))
        z_path_tangent_into(z, dz_exact, x, p["A"], p["beta"], p["gamma"], z0)
        dz[:, :3] = dz_exact
        flagged = 0  # the design's path is the exact step's
    basis = np.empty((N, 3))
    basis[:, 0] = v
    basis[:, 1] = z
    basis[:, 2] = 1.0
    d_basis = np.zeros((N, 3, len(wrt)))
    for j, name in enumerate(wrt):
        d_basis[:, 1, j] = dz[:, GENERAL.index(name)]
    return np.zeros(N), basis, np.zeros((N, len(wrt))), d_basis, flagged


def dahl_sensitivities(x: np.ndarray, v: np.ndarray, z0: float, p: dict, wrt: Sequence[str]):
    """Basis ``[x, v, z, 1]`` and its derivative with respect to sigma."""
    from ._dahl_kernels import dahl_z_tangent_into

    _unsupported("dahl", wrt, ("sigma",))
    N = x.shape[0]
    z = np.empty(N)
    dz = np.empty(N)
    dahl_z_tangent_into(z, dz, x, p["sigma"], z0)
    d_basis = np.zeros((N, 4, len(wrt)))
    if wrt:
        d_basis[:, 2, 0] = dz
    basis = np.column_stack([x, v, z, np.ones_like(x)])
    return np.zeros(N), basis, np.zeros((N, len(wrt))), d_basis


def spencer_sensitivities(t: np.ndarray, x: np.ndarray, v: np.ndarray, y0: float, z0: float,
                          p: dict, wrt: Sequence[str], tol: float):
    """Offset ``c1*ydot`` (k1 = 0), basis ``[x - x0]`` and their derivatives.

    Also returns the number of steps the integrator accepted at its step-size floor.
    """
    from ._spencer_kernels import SENSITIVITY_PARAMETERS, spencer_sensitivity_path_into

    _unsupported("spencer", wrt, (*SENSITIVITY_PARAMETERS, "x0"))
    N = x.shape[0]
    state = np.zeros(3)
    kernel = [w for w in wrt if w != "x0"]
    idx = np.array([SENSITIVITY_PARAMETERS.index(w) for w in kernel], dtype=np.int64)
    offset = np.empty(N)
    d_kernel = np.empty((N, idx.size))
    if N:
        spencer_sensitivity_path_into(offset, t, x, v, p["alpha"], p["c0"], p["c1"], p["k0"],
                                      0.0, p["x0"], p["A"], p["beta"], p["gamma"], p["n"],
                                      y0, z0, tol, state, idx, d_kernel)
    d_offset = np.zeros((N, len(wrt)))
    d_basis = np.zeros((N, 1, len(wrt)))
    for j, name in enumerate(wrt):
        if name == "x0":
            d_basis[:, 0, j] = -1.0
        else:
            d_offset[:, j] = d_kernel[:, kernel.index(name)]
    basis = (x - p["x0"])[:, None]
    return offset, basis, d_offset, d_basis, int(state[2])
