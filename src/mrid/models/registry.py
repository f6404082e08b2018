"""The registry of model names: ``get_model("bouc-wen")`` -> :class:`BoucWen`."""

from __future__ import annotations

from ..exceptions import ModelError
from .base import HysteresisModel
from .bingham import Bingham
from .bouc_wen import BoucWen
from .dahl import Dahl
from .spencer import Spencer
from .tanh import HyperbolicTangent

#: model name -> class
MODELS: dict[str, type[HysteresisModel]] = {
    cls.name: cls for cls in (BoucWen, Spencer, Bingham, Dahl, HyperbolicTangent)
}


def get_model(name: str) -> type[HysteresisModel]:
    """The model class registered under ``name``.

    Raises
    ------
    ModelError
        For an unknown name; the message lists the valid ones.
    """
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ModelError(
            f"unknown model {name!r} (expected one of {', '.join(sorted(MODELS))})"
        ) from None
