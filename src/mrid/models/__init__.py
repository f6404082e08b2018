"""Hysteresis models of MR devices; parameters declared once as data.

Importing this package does not compile anything: the numba kernels compile on
first call (``cache=True``, so once per machine).

Models (registry names): :class:`BoucWen` (``"bouc-wen"``, the seed's Eq. 2-3),
:class:`Spencer` (``"spencer"``), :class:`Bingham` (``"bingham"``),
:class:`Dahl` (``"dahl"``), :class:`HyperbolicTangent` (``"tanh"``).
"""

from __future__ import annotations

from .base import HysteresisModel, ParameterSpec, SearchTransform, velocity_from_displacement
from .bingham import Bingham
from .bouc_wen import BoucWen, bouc_wen_torque_batch
from .dahl import Dahl
from .registry import DEFAULT_MODEL, MODELS, get_model, register_model
from .spencer import SPENCER_1997_SI, Spencer, spencer_1997_params, spencer_current_law
from .tanh import HyperbolicTangent

__all__ = [
    "DEFAULT_MODEL",
    "MODELS",
    "SPENCER_1997_SI",
    "Bingham",
    "BoucWen",
    "Dahl",
    "HyperbolicTangent",
    "HysteresisModel",
    "ParameterSpec",
    "SearchTransform",
    "Spencer",
    "bouc_wen_torque_batch",
    "get_model",
    "register_model",
    "spencer_1997_params",
    "spencer_current_law",
    "velocity_from_displacement",
]
