"""Zeros per record: a sensor zero that differs from file to file, fitted or estimated.

A force (torque) sensor and a displacement transducer are zeroed per test on most
rigs, so records from separate files carry zeros of their own: raw files whose force
zero sits 100 N off beside files the lab had centred.  One model offset shared by all
records cannot follow that.  ``per_record=["f0"]`` gives each record its own load zero,
one more linear column (of ones) per record inside the variable projection, so it
costs no search; the model's own load offset (:attr:`~mrid.models.HysteresisModel.load_offset`)
is then held at 0, since the zeros carry it.

A displacement zero (``"x0"``) does what the model's
:attr:`~mrid.models.HysteresisModel.displacement_zero` declares: nothing for a model
whose displacement enters only through its changes (Bouc-Wen, Bingham); a constant load
``-k*x0`` for one where it enters through a stiffness (Dahl, Spencer), which the load
zero per record already holds; a different loop for one where it enters nonlinearly
(tanh's ``sgn(x)``), which is not supported yet.

A table fitted with zeros per record is a device without a sensor zero: :func:`mrid.fitting.predict`
estimates a held-out record's load zero from its own samples (the mean residual past the
burn-in), as a zero calibrated per test would be, and says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import InputError

#: the zeros a record can have: its load zero and its displacement zero
ZERO_NAMES = ("f0", "x0")
#: ``per_record`` value that chooses by where the records come from (:func:`default_per_record`)
AUTO = "auto"


def parse_per_record(per_record: str | Sequence[str] | None) -> list[str]:
    """``"f0,x0"`` or ``["f0"]`` -> the names, checked; None or ``"none"`` -> [].

    Raises
    ------
    InputError
        A name other than ``f0`` (the load zero) and ``x0`` (the displacement zero).
    """
    if per_record is None:
        return []
    items = per_record.split(",") if isinstance(per_record, str) else list(per_record)
    names = [str(n).strip() for n in items if str(n).strip()]
    if names == ["none"]:
        return []
    unknown = [n for n in names if n not in ZERO_NAMES]
    if unknown:
        raise InputError(f"per_record: {', '.join(map(repr, unknown))} is not a zero mrid fits per record "
                         "(f0: the load zero, x0: the displacement zero; or none)")
    return list(dict.fromkeys(names))


def from_separate_files(records: Sequence[Any]) -> bool:
    """True when there are several records and each comes from a file of its own
    (``metadata["file"]``, set by the text and folder readers)."""
    files = [r.metadata.get("file") for r in records]
    return len(files) > 1 and all(files) and len(set(files)) == len(files)


def default_per_record(records: Sequence[Any]) -> list[str]:
    """The zeros a fit gives each record by default (``per_record="auto"``): a load zero
    per record (``["f0"]``) when the records come from separate files, else none.

    Chosen by cross-validation (docs/fitting.md, "Zeros per record"): on files that
    carry zeros of their own it brings the held-out error to the noise, and on files
    centred by their author it changes the held-out error by less than 0.001 points.
    """
    return ["f0"] if from_separate_files(records) else []


def resolve(model_class: type, per_record: str | Sequence[str] | None,
            records: Sequence[Any]) -> tuple[bool, list[str]]:
    """(whether each record gets a load zero, notes for the fit's report) for a model.

    Raises
    ------
    InputError
        An unknown name, or a displacement zero for a model whose loop shape depends on it.
    """
    auto = isinstance(per_record, str) and per_record.strip().lower() == AUTO
    names = default_per_record(records) if auto else parse_per_record(per_record)
    load = "f0" in names
    notes: list[str] = []
    if "x0" in names:
        kind = model_class.displacement_zero
        if kind == "none":
            notes.append(f"x0 per record: {model_class.name} depends on the displacement only through its "
                         "changes, so a displacement zero changes nothing; not fitted")
        elif kind == "load":
            if not load:
                notes.append(f"x0 per record: {model_class.name}'s displacement enters only through a stiffness, "
                             "so a displacement zero adds a constant load: fitted as a load zero per record (f0)")
            load = True
        else:
            raise InputError(f"per_record: x0 (a displacement zero per record) is not supported for "
                             f"{model_class.name}, whose loop depends on where the displacement's zero is; "
                             "centre each file's displacement, or fit f0 only")
    if load and len(records) < 2:
        load = False  # one record: its zero is the model's offset
    return load, notes


def fitted_load_zeros(table: Any) -> bool:
    """Whether ``table`` was fitted with a load zero per record (its ``fit`` metadata)."""
    fit = (getattr(table, "metadata", None) or {}).get("fit") or {}
    return "f0" in (fit.get("per_record") or ())


def estimate_load_zero(load: np.ndarray, predicted: np.ndarray, used: slice) -> float:
    """The record's load zero: the mean of measured minus modelled load over ``used`` [N*m or N]
    (the least-squares constant, as inside the fit)."""
    return float(np.mean(load[used] - predicted[used]))
