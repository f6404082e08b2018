"""Identification: variable-projection residuals, trust-region global and per-record fits, results."""

from .fit import DEFAULT_SOLVER, fit_global, fit_records
from .predict import Prediction, predict
from .result import FitResult, RecordFit
from .velocity import savgol_velocity

__all__ = ["DEFAULT_SOLVER", "FitResult", "Prediction", "RecordFit", "fit_global", "fit_records",
           "predict", "savgol_velocity"]
