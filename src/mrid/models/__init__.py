"""Hysteresis models of MR devices; parameters declared once as data.

Importing this package does not compile anything: the numba kernels compile on
first call (``cache=True``, so once per machine).  :func:`step_cfunc` (the decorator of
a model's one compiled step, contract in docs/models.md "Adding a model") and
:data:`STEP_SIGNATURE` import numba on first access.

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

#: public names that import numba, resolved on first access
_LAZY = {"step_cfunc": "._stepping", "STEP_SIGNATURE": "._stepping"}


def __getattr__(name: str):  # noqa: ANN202
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_MODEL",
    "MODELS",
    "SPENCER_1997_SI",
    "STEP_SIGNATURE",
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
    "step_cfunc",
    "velocity_from_displacement",
]
