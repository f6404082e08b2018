"""mrid: identify models of magnetorheological (MR) devices from measured hysteresis loops.

The public API is re-exported here lazily, so ``import mrid`` stays light (no
matplotlib, no numba compilation at import time).
"""

from __future__ import annotations

import importlib
from typing import Any

from . import _numba_cache

_numba_cache.configure()  # before numba is imported: a cache directory that can be written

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
    "SegmentationError": "mrid.exceptions",
    "ModelError": "mrid.exceptions",
    # loops and energy
    "LoopRecord": "mrid.loops",
    "RecordSet": "mrid.loops",
    "read_loops": "mrid.loops",
    "write_loops": "mrid.loops",
    "segment_cycles": "mrid.loops",
    "damping_table": "mrid.energy",
    "equivalent_damping": "mrid.energy",
    "energy_dissipated_per_cycle": "mrid.energy",
    "shoelace_area": "mrid.energy",
    # models
    "get_model": "mrid.models",
    "BoucWen": "mrid.models",
    "Spencer": "mrid.models",
    "Bingham": "mrid.models",
    "Dahl": "mrid.models",
    "HyperbolicTangent": "mrid.models",
    "ParameterSpec": "mrid.models",
    "bouc_wen_torque_batch": "mrid.models",
    "velocity_from_displacement": "mrid.models",
    # tables and fits
    "ParameterTable": "mrid.tables",
    "read_table": "mrid.tables",
    "seed_table": "mrid.tables",
    "fit_global": "mrid.fitting",
    "fit_records": "mrid.fitting",
    "predict": "mrid.fitting",
    "FitResult": "mrid.fitting",
    # the device in control studies
    "MRDevice": "mrid.device",
    "CoilLag": "mrid.device",
    "fit_holdout": "mrid.crossval",
    "cross_validate": "mrid.crossval",
    "compare_models": "mrid.crossval",
    "EnvelopeWarning": "mrid.envelope",
    # which test to run next
    "plan_tests": "mrid.planning",
    "make_plan": "mrid.planning",
    "TestPlan": "mrid.planning",
    # closed loop
    "simulate": "mrid.validation",
    "run_scenarios": "mrid.validation",
    "sweep": "mrid.validation",
    "compare_paper": "mrid.validation",
    # many devices (Dask)
    "fit_many": "mrid.batch",
    # bundled data
    "load_seed_gearbox": "mrid.datasets",
    "load_utfsm": "mrid.datasets",
    "load_utfsm_fast": "mrid.datasets",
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
