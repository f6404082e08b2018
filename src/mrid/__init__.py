"""mrid: identify models of magnetorheological (MR) devices from measured hysteresis loops.

The public API is re-exported here lazily, so ``import mrid`` stays light (no
matplotlib, no numba compilation at import time).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "MridError": "mrid.exceptions",
    "InputError": "mrid.exceptions",
    "ComputationError": "mrid.exceptions",
    "LoopFormatError": "mrid.exceptions",
    "FitError": "mrid.exceptions",
    "TableError": "mrid.exceptions",
    "ExtrapolationError": "mrid.exceptions",
    "SimulationError": "mrid.exceptions",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mrid' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_EXPORTS))


__all__ = ["__version__", *_EXPORTS]
