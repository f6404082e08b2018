"""The arm (Eq. 4) and the gearbox parameters it reads from a table or a model.

The gearbox torque is the Bouc-Wen torque ``T_VD = c*dphi/dt + alpha*z`` (seed Eq. 2-3)
at the coil current.  The simulation kernel interpolates the five Bouc-Wen parameters
linearly on a uniform current grid; :func:`gearbox_grid` builds that grid from a
:class:`~mrid.tables.ParameterTable` of a Bouc-Wen model (its current law) or from one
:class:`~mrid.models.BoucWen` (constant parameters, no current dependence).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .. import seed
from ..exceptions import ExtrapolationError, InputError
from ..models import BoucWen
from ..tables import ParameterTable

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


#: what the validator accepts as a gearbox
Gearbox = ParameterTable | BoucWen


def gearbox_refusal(gearbox: object, currents: tuple[float, float] = (0.0, 1.0), *,
                    clamp: bool = False) -> InputError | None:
    """Why ``gearbox`` cannot be the seed's arm's gearbox at the controller ``currents``
    [A], as the exception to raise; None when it can.

    The one statement of the rules (the validator raises the answer, the report prints
    it when it skips the closed loop): a :class:`~mrid.tables.ParameterTable` of a
    Bouc-Wen model, rotary (torque [N*m] against angle [rad]), with n = 2 (the exact step
    of seed Eq. 3), whose current range holds ``currents`` unless ``clamp``; or one
    :class:`~mrid.models.BoucWen` model with n = 2.

    Returns
    -------
    InputError, ExtrapolationError or None
        :class:`~mrid.exceptions.ExtrapolationError` for currents outside the table's
        range, :class:`~mrid.exceptions.InputError` for anything else.
    """
    if isinstance(gearbox, BoucWen):
        n = np.asarray(gearbox.params["n"], dtype=float)
    elif isinstance(gearbox, ParameterTable):
        if not issubclass(gearbox.model_class, BoucWen):
            return InputError(f"the closed-loop validator models the seed's gearbox with Bouc-Wen (Eq. 2-3); "
                              f"this table is a {gearbox.model_name} table")
        if gearbox.kind != "rotary":
            return InputError("the seed's arm needs a rotary gearbox (torque [N*m] against angle [rad]); "
                              f"got a {gearbox.kind} (force) table")
        n = np.asarray(gearbox.values["n"], dtype=float)
    else:
        return InputError(f"the gearbox must be a ParameterTable or a BoucWen model, got {type(gearbox).__name__}")
    if not np.allclose(n, 2.0):
        return InputError("the validator's exact Bouc-Wen step needs n = 2 (seed Eq. 3)")
    lo, hi = float(currents[0]), float(currents[1])
    if isinstance(gearbox, ParameterTable) and not clamp:
        t_lo, t_hi = gearbox.current_range
        tol = 1e-12 * max(1.0, abs(t_hi))
        if lo < t_lo - tol or hi > t_hi + tol:
            return ExtrapolationError(
                f"controller currents [{lo:g}, {hi:g}] A lie outside the table's range "
                f"[{t_lo:g}, {t_hi:g}] A; pass clamp=True (mrid validate --clamp) to clamp them")
    return None


def gearbox_grid(
    gearbox: Gearbox,
    currents: tuple[float, float],
    *,
    clamp: bool = False,
    points: int = 101,
) -> GearboxGrid:
    """Bouc-Wen parameters on ``points`` currents spanning ``currents`` [A].

    Parameters
    ----------
    gearbox : ParameterTable or BoucWen
        A rotary parameter table of a Bouc-Wen model (its current law between the
        tabulated currents), or one :class:`~mrid.models.BoucWen` model (used at
        every current).
    currents : tuple of float
        (small, large) controller currents [A].
    clamp : bool
        Clamp currents outside the table's range to its ends instead of raising
        :class:`~mrid.exceptions.ExtrapolationError`.
    points : int
        Grid size between the small and the large current.

    Raises
    ------
    InputError
        For anything but a ParameterTable or a BoucWen, a table of another model or
        of a linear device, or an exponent n other than 2.
    ExtrapolationError
        If the controller currents lie outside the table's current range and ``clamp``
        is False.
    """
    refusal = gearbox_refusal(gearbox, currents, clamp=clamp)
    if refusal is not None:
        raise refusal
    lo, hi = float(currents[0]), float(currents[1])
    if isinstance(gearbox, BoucWen):
        grid = np.array([lo])
        params = {k: np.array([v]) for k, v in gearbox.params.items()}
        source = f"model {type(gearbox).__name__} (no current dependence)"
    else:
        grid = np.linspace(lo, hi, points) if hi > lo else np.array([lo])
        params = gearbox.parameters_at(grid, clamp=clamp)
        source = f"table {gearbox.model_name}"
    values = np.vstack([np.broadcast_to(np.asarray(params[k], dtype=float), grid.shape)
                        for k in PARAMETER_NAMES])
    if not np.all(np.isfinite(values)):
        raise InputError("the gearbox parameters hold non-finite values at the controller currents")
    for k in range(grid.size):  # the model's own admissible region, as table and predict check it
        try:
            BoucWen(**{name: float(values[j, k]) for j, name in enumerate(PARAMETER_NAMES)}, n=2.0)
        except InputError as exc:
            raise InputError(f"the gearbox parameters at {float(grid[k]):g} A: {exc}") from None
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
