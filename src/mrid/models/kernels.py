"""Public names of the models' numba kernels, for compiled code outside :mod:`mrid.models`.

These are the exact steps the models use (``BoucWen.torque``, ``Spencer.torque``,
``Dahl.torque``); :mod:`mrid.device` calls them so that a device driven by a current
history steps its internal state exactly as the models do.  All are ``numba.njit``
functions and can be called from users' own compiled loops.

* :func:`bouc_wen_step_z` ``(z, dx, A, beta, gamma) -> z``: seed Eq. 3 with n = 2,
  exact for a displacement linear over the step [rad or m].
* :func:`bouc_wen_step_z_general` ``(z, dx, A, beta, gamma, n, tol) -> z``: any n >= 1.
* :func:`dahl_z_path_into` ``(out, x, sigma, z0)``: the Dahl variable along a path.
* :func:`spencer_path_into`: Spencer et al.'s (1997) force along a path, final
  state into ``state_out`` (see :mod:`mrid.models._spencer_kernels`).
"""

from __future__ import annotations

from ._bouc_wen_general import step_z_general as bouc_wen_step_z_general
from ._bouc_wen_kernels import step_z as bouc_wen_step_z
from ._dahl_kernels import dahl_z_path_into
from ._spencer_kernels import spencer_path_into
from .bouc_wen import GENERAL_N_TOL
from .spencer import SPENCER_TOL

__all__ = ["GENERAL_N_TOL", "SPENCER_TOL", "bouc_wen_step_z", "bouc_wen_step_z_general",
           "dahl_z_path_into", "spencer_path_into"]
