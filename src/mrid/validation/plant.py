"""The arm (Eq. 4) and the gearbox parameters it reads from a table or a model.

The gearbox torque is the Bouc-Wen torque ``T_VD = c*dphi/dt + alpha*z`` (seed Eq. 2-3)
at the coil current.  The simulation kernel interpolates the five Bouc-Wen parameters
linearly on a uniform current grid; :func:`gearbox_grid` builds that grid from any
parameter table (``table.parameters_at(currents, clamp=...)``) or from one model
(constant parameters, no current dependence).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .. import seed
from ..exceptions import ExtrapolationError, InputError

PARAMETER_NAMES = ("alpha", "c", "A", "beta", "gamma")


@dataclass(frozen=True)
class Arm:
    """The seed's robotic arm (Section 3.1).

    Parameters
    ----------
    inertia : float
        Moment of inertia of the arm and load about the output shaft [kg*m^2].  Seed: 0.922.
    gear_ratio : float
        Motor-to-arm torque ratio; the motor turns ``gear_ratio`` times faster.  Seed: 5 [1].
    friction : float
        Coulomb friction T_f of the system [N*m].  Seed: 0.05.
    initial_position : float or None
        Arm position at t = 0 [rad]; ``None`` uses the trajectory's start.
    initial_velocity : float
        Arm velocity at t = 0 [rad/s].
    """

    inertia: float = seed.ARM_INERTIA
    gear_ratio: float = seed.GEAR_RATIO
    friction: float = seed.SYSTEM_FRICTION
    initial_position: float | None = None
    initial_velocity: float = 0.0

    def __post_init__(self) -> None:
        if not self.inertia > 0.0:
            raise InputError(f"inertia must be > 0 [kg*m^2], got {self.inertia!r}")
        if not self.gear_ratio > 0.0:
            raise InputError(f"gear_ratio must be > 0, got {self.gear_ratio!r}")
        if not self.friction >= 0.0:
            raise InputError(f"friction must be >= 0 [N*m], got {self.friction!r}")


ARM_FIELDS = tuple(f.name for f in fields(Arm))


@dataclass(frozen=True)
class GearboxGrid:
    """Bouc-Wen parameters on a uniform current grid, as the kernel reads them.

    Attributes
    ----------
    current : numpy.ndarray
        Uniform grid of coil currents [A].
    values : numpy.ndarray
        (5, n) array of alpha [N*m], c [N*m*s/rad], A, beta, gamma on ``current``.
    source : str
        What the grid was built from.
    """

    current: np.ndarray
    values: np.ndarray
    source: str

    @property
    def i0(self) -> float:
        return float(self.current[0])

    @property
    def di(self) -> float:
        return float(self.current[1] - self.current[0]) if self.current.size > 1 else 1.0


def _model_parameters(model: Any) -> dict[str, float]:
    """alpha, c, A, beta, gamma of one model object or mapping."""
    src: Any = model
    for attr in ("parameters", "params", "values"):
        cand = getattr(model, attr, None)
        if isinstance(cand, Mapping):
            src = cand
            break
    out = {}
    for name in PARAMETER_NAMES:
        if isinstance(src, Mapping) and name in src:
            value = src[name]
        elif hasattr(src, name):
            value = getattr(src, name)
        else:
            raise InputError(
                f"cannot read Bouc-Wen parameter {name!r} from {type(model).__name__}; pass a "
                "parameter table (with parameters_at) or a Bouc-Wen model"
            )
        value = getattr(value, "value", value)  # lmfit-like Parameter
        out[name] = float(value)
    return out


def _model_exponent(model: Any) -> Any:
    """The Bouc-Wen exponent n of a model or mapping, if it declares one."""
    for attr in ("parameters", "params", "values"):
        cand = getattr(model, attr, None)
        if isinstance(cand, Mapping) and "n" in cand:
            return getattr(cand["n"], "value", cand["n"])
    if isinstance(model, Mapping) and "n" in model:
        return model["n"]
    return None


def gearbox_grid(
    table_or_model: Any,
    currents: tuple[float, float],
    *,
    clamp: bool = False,
    points: int = 101,
) -> GearboxGrid:
    """Bouc-Wen parameters on ``points`` currents spanning ``currents`` [A].

    Parameters
    ----------
    table_or_model : ParameterTable or model
        A table with ``parameters_at(currents, clamp=...)`` and ``current_range``, or
        one Bouc-Wen model (its parameters are used at every current).
    currents : tuple of float
        (small, large) controller currents [A].
    clamp : bool
        Clamp currents outside the table's range to its ends instead of raising
        :class:`~mrid.exceptions.ExtrapolationError`.
    points : int
        Grid size between the small and the large current.

    Raises
    ------
    ExtrapolationError
        If the controller currents lie outside the table's current range and ``clamp``
        is False.
    """
    lo, hi = float(currents[0]), float(currents[1])
    name = getattr(table_or_model, "model_name", None) or getattr(table_or_model, "name", None)
    if isinstance(name, str) and name.lower().replace("_", "-") not in ("bouc-wen", "boucwen"):
        raise InputError(f"the validator needs a Bouc-Wen gearbox model, got {name!r}")
    if getattr(table_or_model, "kind", "rotary") != "rotary":
        raise InputError("the seed's arm needs a rotary gearbox (torque [N*m] against angle [rad]); "
                         f"got a {table_or_model.kind} (force) table")
    n_exp: Any = None
    if hasattr(table_or_model, "parameters_at"):
        if not clamp and hasattr(table_or_model, "current_range"):
            t_lo, t_hi = table_or_model.current_range
            tol = 1e-12 * max(1.0, abs(t_hi))
            if lo < t_lo - tol or hi > t_hi + tol:
                raise ExtrapolationError(
                    f"controller currents [{lo:g}, {hi:g}] A lie outside the table's range "
                    f"[{t_lo:g}, {t_hi:g}] A; pass clamp=True (mrid validate --clamp) to clamp them"
                )
        grid = np.linspace(lo, hi, points) if hi > lo else np.array([lo])
        params = table_or_model.parameters_at(grid, clamp=clamp)
        n_exp = params.get("n")
        values = np.vstack(
            [
                np.broadcast_to(np.asarray(params[k], dtype=float), grid.shape)
                for k in PARAMETER_NAMES
            ]
        )
        source = f"table {getattr(table_or_model, 'model_name', type(table_or_model).__name__)}"
    else:
        params = _model_parameters(table_or_model)
        n_exp = _model_exponent(table_or_model)
        grid = np.array([lo])
        values = np.array([[params[k]] for k in PARAMETER_NAMES], dtype=float)
        source = f"model {type(table_or_model).__name__} (no current dependence)"
    if n_exp is not None and not np.allclose(np.asarray(n_exp, dtype=float), 2.0):
        raise InputError("the validator's exact Bouc-Wen step needs n = 2 (seed Eq. 3)")
    if not np.all(np.isfinite(values)):
        raise InputError("the gearbox parameters hold non-finite values at the controller currents")
    if np.any(values[2] <= 0.0) or np.any(values[3] + values[4] <= 0.0):
        raise InputError("the Bouc-Wen parameters need A > 0 and beta + gamma > 0")
    return GearboxGrid(
        current=np.ascontiguousarray(grid), values=np.ascontiguousarray(values), source=source
    )


def hysteretic_energy(
    z: np.ndarray, alpha: float, A: float, beta: float, gamma: float
) -> np.ndarray:
    """Storage function of the n = 2 Bouc-Wen element [J], zero at z = 0.

    ``U(z) = -alpha/(2*b) * ln(1 - b*z^2/A)`` with ``b = beta - gamma`` (the unloading
    coefficient); ``alpha*z^2/(2*A)`` for ``b = 0``.  With it the gearbox is passive:
    ``T_VD*dphi/dt - dU/dt >= 0`` along any motion inside the yield surface, which is
    what the energy test checks (displacement in rad, constant current).
    """
    z = np.asarray(z, dtype=float)
    b = beta - gamma
    if b == 0.0:
        return alpha * z * z / (2.0 * A)
    return -alpha / (2.0 * b) * np.log1p(-b * z * z / A)


class Table1Gearbox:
    """The seed's Table 1 with linear interpolation in current: a stand-in table.

    Used when :func:`mrid.tables.seed_table` is not available, and by the tests as a
    minimal object with the ``ParameterTable`` interface the validator reads
    (``model_name``, ``current_range``, ``parameters_at``).

    Parameters
    ----------
    reading : {"text-order", "swapped"}
        Which of Table 1's unlabelled constants is A, beta, gamma (:mod:`mrid.seed`).
    """

    model_name = "bouc-wen"

    def __init__(self, reading: str = seed.DEFAULT_READING) -> None:
        self.reading = reading
        self.constants = seed.table1_constants(reading)
        self.currents = seed.TABLE1_CURRENT

    @property
    def current_range(self) -> tuple[float, float]:
        """(lowest, highest) current [A]."""
        return float(self.currents[0]), float(self.currents[-1])

    def parameters_at(self, currents: Any, clamp: bool = False) -> dict[str, np.ndarray]:
        """alpha [N*m], c [N*m*s/rad], A, beta, gamma at ``currents`` [A]."""
        i = np.atleast_1d(np.asarray(currents, dtype=float))
        lo, hi = self.current_range
        if not clamp and (np.any(i < lo) or np.any(i > hi)):
            raise ExtrapolationError(f"current outside the table's range [{lo:g}, {hi:g}] A")
        i = np.clip(i, lo, hi)
        A, beta, gamma = self.constants
        return {
            "alpha": np.interp(i, self.currents, seed.TABLE1_ALPHA),
            "c": np.interp(i, self.currents, seed.TABLE1_C),
            "A": np.full(i.shape, A),
            "beta": np.full(i.shape, beta),
            "gamma": np.full(i.shape, gamma),
        }
