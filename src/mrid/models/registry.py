"""The registry of model names: ``get_model("bouc-wen")`` -> :class:`BoucWen`."""

from __future__ import annotations

from ..exceptions import ModelError
from .base import MODELS, HysteresisModel, get_model
from .bingham import Bingham
from .bouc_wen import BoucWen
from .dahl import Dahl
from .spencer import Spencer
from .tanh import HyperbolicTangent

# model name -> class: the bundled models (MODELS lives in base.py, where from_dict reads it)
MODELS.update({cls.name: cls for cls in (BoucWen, Spencer, Bingham, Dahl, HyperbolicTangent)})


#: the model fitted when none is named: the seed's (Eq. 2-3)
DEFAULT_MODEL = BoucWen.name


def register_model(model_class: type[HysteresisModel]) -> type[HysteresisModel]:
    """Register a model class under its ``name`` (usable as a class decorator).

    A model declares everything a fit needs (:class:`~mrid.models.HysteresisModel`),
    so registering it is all it takes for :func:`mrid.fitting.fit_global`, parameter
    tables and the CLI to use it.

    Raises
    ------
    ModelError
        When the class is not a HysteresisModel, has no name, or the name is taken
        by another class.
    """
    if not (isinstance(model_class, type) and issubclass(model_class, HysteresisModel)):
        raise ModelError(f"register_model: {model_class!r} is not a HysteresisModel subclass")
    if not model_class.name:
        raise ModelError(f"register_model: {model_class.__name__} has no registry name")
    other = MODELS.get(model_class.name)
    if other is not None and other is not model_class:
        raise ModelError(f"register_model: the name {model_class.name!r} is taken by {other.__name__}")
    MODELS[model_class.name] = model_class
    return model_class


__all__ = ["DEFAULT_MODEL", "MODELS", "get_model", "register_model"]
