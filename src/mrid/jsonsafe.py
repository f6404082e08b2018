"""The one JSON helper: turn results and metadata into values ``json.dumps`` accepts."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def json_safe(obj: Any) -> Any:
    """A JSON-safe copy of ``obj``.

    Mappings get string keys, tuples and arrays become lists, numpy scalars Python
    scalars, non-finite floats ``None`` (JSON has no NaN or inf, and
    ``json.dumps(..., allow_nan=False)`` must succeed), and any other object its
    ``str()``.
    """
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str | int | bool):
        return obj
    return str(obj)
