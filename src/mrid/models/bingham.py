"""The Bingham (Coulomb friction + viscous) model of an MR device."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import HysteresisModel, ParameterSpec, scale_warning


def _sign(v: np.ndarray, v_smooth: float) -> np.ndarray:
    if v_smooth > 0.0:
        with np.errstate(over="ignore"):  # v/v_smooth -> +-inf for a tiny scale: tanh = +-1
            return np.tanh(v / v_smooth)
    return np.sign(v)


class Bingham(HysteresisModel):
    r"""Bingham model: Coulomb friction in parallel with a viscous damper.

    Parameters
    ----------
    f_c : float
        Friction (yield) torque [N*m] (linear: force [N]).
    c0 : float
        Viscous coefficient [N*m*s/rad] (linear: [N*s/m]).
    f0 : float
        Offset torque, e.g. an accumulator's preload [N*m] (linear: [N]).
    v_smooth : float
        Velocity scale of the smoothed sign [rad/s] (linear: [m/s]); 0 (the default)
        gives the exact sign function.

    Notes
    -----
    Stanway, Sproston & Stevens (1987), as written by Spencer et al., "Phenomenological
    model for magnetorheological dampers", J. Eng. Mech. 123(3):230-238, 1997,
    doi:10.1061/(ASCE)0733-9399(1997)123:3(230), Eq. 1:

    .. math:: F = f_c\,\mathrm{sgn}(\dot x) + c_0\dot x + f_0

    with ``sgn`` replaced by ``tanh(v/v_smooth)`` when ``v_smooth > 0`` (a common
    regularisation; it makes the output continuous in v).  The model is memoryless
    (no internal state); for the seed's rotary device read x as the shaft angle.
    For a pure viscous loop (``f_c = f0 = 0``) the seed's Eq. 1 gives
    ``C_eq = c0`` exactly.
    """

    name: ClassVar[str] = "bingham"
    equations: ClassVar[str] = "Bingham: F = f_c*sgn(v) + c0*v + f0 (sgn(v) -> tanh(v/v_smooth) when v_smooth > 0)"
    parameters: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("f_c", "N*m", 1.0, 0.0, 1e9, 1.0, True, "friction (yield) torque"),
        ParameterSpec("c0", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("f0", "N*m", 0.0, -1e9, 1e9, 1.0, False, "offset torque"),
        ParameterSpec("v_smooth", "rad/s", 0.0, 0.0, 1e6, 0.01, False,
                      "velocity scale of the smoothed sign (0: exact sign)"),
    )
    linear: ClassVar[tuple[str, ...]] = ("f_c", "c0", "f0")
    step_parameters: ClassVar[tuple[str, ...]] = ("f_c", "c0", "f0", "v_smooth")

    @classmethod
    def step_kernel(cls) -> Any:
        """The memoryless output (:mod:`mrid.models._bingham_kernels`)."""
        from ._bingham_kernels import bingham_step

        return bingham_step
    load_offset: ClassVar[str | None] = "f0"
    displacement_zero: ClassVar[str] = "none"

    @classmethod
    def fit_diagnostics(cls, values: Any, currents: np.ndarray, scales: Any) -> list[str]:
        """A smoothing velocity above the data's top velocity: the friction never saturates."""
        return scale_warning("v_smooth", values["v_smooth"], scales["top_velocity"], "top velocity",
                             "tanh(v/v_smooth) never saturates, so f_c acts as a second viscous term")

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):  # noqa: ANN001, ANN206
        return p["f_c"] * _sign(v, p["v_smooth"]) + p["c0"] * v + p["f0"]

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, **nonlinear_params: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset (zeros) and basis ``[sgn(v), v, 1]`` of ``(f_c, c0, f0)``.

        Parameters
        ----------
        time, displacement, velocity : array_like
            [s], [rad], [rad/s] as in :meth:`torque`.
        **nonlinear_params : float
            ``v_smooth`` [rad/s].
        """
        p = cls._design_params(nonlinear_params)
        _, x, v = cls._inputs(time, displacement, velocity)
        basis = np.column_stack([_sign(v, p["v_smooth"]), v, np.ones_like(v)])
        return np.zeros(x.shape[0]), basis
