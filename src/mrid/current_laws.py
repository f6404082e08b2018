"""Current laws: how a model parameter varies with coil current I [A].

Interpolating laws pass through the tabulated values (``"linear"``, ``"pchip"`` —
monotone piecewise-cubic, no overshoot between currents); fitted laws smooth them
(``"poly1"``, ``"poly2"``, ``"poly3"`` — least-squares polynomials, ``poly1`` being
the linear laws of Spencer et al. 1997; ``"exp-sat"`` — the saturating form
p(I) = p0 + p1*(1 - exp(-I/I_s)) used for MR yield stress, e.g. Yang et al. 2004,
doi:10.1061/(ASCE)0733-9399(2004)130:9(1107)).

A law never extrapolates by itself: :class:`CurrentLaw` refuses currents outside
the tabulated range unless ``out_of_range`` is ``"clamp"`` (hold the end value) or
``"extrapolate"`` (continue the law), and the choice is recorded by the table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .exceptions import ExtrapolationError, InputError

METHODS = ("linear", "pchip", "poly1", "poly2", "poly3", "exp-sat")
OUT_OF_RANGE = ("refuse", "clamp", "extrapolate")


def _poly(deg: int) -> Callable[[np.ndarray, np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    def build(currents: np.ndarray, values: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        if currents.size < deg + 1:
            raise InputError(f"current law 'poly{deg}' needs at least {deg + 1} currents, "
                             f"the table has {currents.size}")
        return np.polynomial.Polynomial.fit(currents, values, deg)

    return build


def _linear(currents: np.ndarray, values: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    def law(i: np.ndarray) -> np.ndarray:
        out = np.interp(i, currents, values)
        # continue the end segments (only reached when extrapolation was asked for)
        lo, hi = i < currents[0], i > currents[-1]
        s0 = (values[1] - values[0]) / (currents[1] - currents[0])
        s1 = (values[-1] - values[-2]) / (currents[-1] - currents[-2])
        out[lo] = values[0] + s0 * (i[lo] - currents[0])
        out[hi] = values[-1] + s1 * (i[hi] - currents[-1])
        return out

    return law


def _pchip(currents: np.ndarray, values: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    from scipy.interpolate import PchipInterpolator

    if currents.size == 2:
        return _linear(currents, values)
    return PchipInterpolator(currents, values, extrapolate=True)


def _exp_sat(currents: np.ndarray, values: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    from scipy.optimize import curve_fit

    if currents.size < 3:
        raise InputError(f"current law 'exp-sat' needs at least 3 currents, the table has {currents.size}")

    # measured from the lowest current: the same family a + b*exp(-I/I_s), but exp() cannot
    # overflow for currents far from 0 (e.g. -1e4 A), and the start is as good at any offset
    i0 = float(currents[0])

    def form(i, p0, p1, i_s):
        return p0 + p1 * (1.0 - np.exp(-(i - i0) / i_s))

    span = float(currents[-1] - currents[0]) or 1.0
    p_start = (values[0], values[-1] - values[0], 0.5 * span)
    try:
        popt, _ = curve_fit(form, currents, values, p0=p_start,
                            bounds=([-np.inf, -np.inf, 1e-3 * span], [np.inf, np.inf, 1e3 * span]))
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"current law 'exp-sat' could not be fitted: {exc}") from None
    return lambda i: form(np.asarray(i, dtype=float), *popt)


_BUILDERS = {"linear": _linear, "pchip": _pchip, "poly1": _poly(1), "poly2": _poly(2),
             "poly3": _poly(3), "exp-sat": _exp_sat}


@dataclass(frozen=True)
class CurrentLaw:
    """One parameter as a function of current.

    Parameters
    ----------
    name : str
        Parameter name.
    currents : ndarray
        Tabulated currents, strictly increasing [A].
    values : ndarray
        Parameter values at ``currents`` [parameter's unit].
    method : str
        One of :data:`METHODS`.
    """

    name: str
    currents: np.ndarray
    values: np.ndarray
    method: str = "pchip"

    def __post_init__(self) -> None:
        if self.method not in _BUILDERS:
            raise InputError(f"unknown current law {self.method!r} (expected one of {', '.join(METHODS)})")
        constant = bool(np.all(self.values == self.values[0]))
        if constant:
            law = lambda i: np.full(np.shape(i), float(self.values[0]))  # noqa: E731
        elif self.currents.size < 2:
            raise InputError(f"parameter {self.name!r}: a current law needs at least two currents")
        else:
            law = _BUILDERS[self.method](self.currents, self.values)
        object.__setattr__(self, "_law", law)
        object.__setattr__(self, "constant", constant)

    def __call__(self, current: np.ndarray | float, out_of_range: str = "refuse") -> np.ndarray:
        """Value(s) at ``current`` [A] under the given out-of-range policy."""
        i = np.atleast_1d(np.asarray(current, dtype=float))
        lo, hi = float(self.currents[0]), float(self.currents[-1])
        outside = (i < lo - 1e-12) | (i > hi + 1e-12)
        if outside.any():
            if out_of_range == "refuse":
                bad = float(i[outside][0])
                raise ExtrapolationError(
                    f"current {bad:.10g} A is outside the table's range [{lo:.10g}, {hi:.10g}] A "
                    "(ask for clamping or extrapolation explicitly)")
            if out_of_range == "clamp":
                i = np.clip(i, lo, hi)
            elif out_of_range != "extrapolate":
                raise InputError(f"out_of_range must be one of {', '.join(OUT_OF_RANGE)}, got {out_of_range!r}")
        return np.asarray(self._law(i), dtype=float)  # type: ignore[attr-defined]
