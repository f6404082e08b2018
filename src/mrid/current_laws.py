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
        i = _within_range(i, float(self.currents[0]), float(self.currents[-1]), out_of_range)
        return np.asarray(self._law(i), dtype=float)  # type: ignore[attr-defined]


def _within_range(i: np.ndarray, lo: float, hi: float, out_of_range: str) -> np.ndarray:
    """Currents [A] after the out-of-range policy: refused, clamped or left to extrapolate."""
    outside = (i < lo - 1e-12) | (i > hi + 1e-12)
    if outside.any():
        if out_of_range == "refuse":
            raise ExtrapolationError(
                f"current {float(i[outside][0]):.10g} A is outside the table's range [{lo:.10g}, {hi:.10g}] A "
                "(ask for clamping or extrapolation explicitly)")
        if out_of_range == "clamp":
            return np.clip(i, lo, hi)
        if out_of_range != "extrapolate":
            raise InputError(f"out_of_range must be one of {', '.join(OUT_OF_RANGE)}, got {out_of_range!r}")
    return i


# ---- laws fitted inside the fit: the law's coefficients are the fitted parameters -----------

#: law forms accepted by ``fit_global(laws=...)`` / ``mrid fit --law NAME=FORM``
FIT_LAWS = ("linear", "poly1", "poly2", "poly3", "exp")


@dataclass(frozen=True)
class LawForm:
    """A parametric current law p(I) whose coefficients a fit estimates.

    ``"poly<d>"`` (``"linear"`` = ``poly1``): ``p(I) = sum_k p_I<k> * I**k``, every
    coefficient linear.  ``"exp"``: the saturating ``p(I) = p_p0 + p_p1*(1 - exp(-I/p_Is))``
    (Yang et al. 2004), linear in ``p_p0``, ``p_p1`` and nonlinear in the rate
    current ``p_Is`` [A].  Coefficient names are ``<parameter>_<suffix>``.

    Parameters
    ----------
    form : str
        One of :data:`FIT_LAWS`.
    """

    form: str

    def __post_init__(self) -> None:
        if self.form not in FIT_LAWS:
            raise InputError(f"unknown law {self.form!r} (expected one of {', '.join(FIT_LAWS)})")

    @property
    def degree(self) -> int:
        """Polynomial degree (``exp``: -1)."""
        return 1 if self.form == "linear" else (int(self.form[4:]) if self.form.startswith("poly") else -1)

    @property
    def suffixes(self) -> tuple[str, ...]:
        """Coefficient suffixes, in coefficient order."""
        if self.form == "exp":
            return ("p0", "p1", "Is")
        return tuple(f"I{k}" for k in range(self.degree + 1))

    @property
    def linear(self) -> tuple[bool, ...]:
        """Which coefficients the law is linear in (the rate current of ``exp`` is not)."""
        return (True, True, False) if self.form == "exp" else (True,) * (self.degree + 1)

    def coefficient_unit(self, k: int, unit: str) -> str:
        """Unit of coefficient ``k`` for a parameter in ``unit``."""
        if self.form == "exp":
            return "A" if k == 2 else unit
        if k == 0:
            return unit
        return f"{unit}/A" if k == 1 else f"{unit}/A^{k}"

    def weights(self, current: float | np.ndarray, nonlinear: dict[int, float]) -> np.ndarray:
        """d p / d (linear coefficients) at ``current`` [A], given the nonlinear ones by index."""
        i = np.asarray(current, dtype=float)
        if self.form == "exp":
            return np.stack([np.ones_like(i), 1.0 - np.exp(-i / nonlinear[2])])
        return np.stack([i**k for k in range(self.degree + 1)])

    def value(self, current: float | np.ndarray, coefficients: np.ndarray | list) -> np.ndarray:
        """p(I) from all coefficients, in coefficient order [parameter's unit]."""
        c = [float(v) for v in coefficients]
        lin = [v for v, is_lin in zip(c, self.linear, strict=True) if is_lin]
        nl = {k: v for k, (v, is_lin) in enumerate(zip(c, self.linear, strict=True)) if not is_lin}
        return np.tensordot(lin, self.weights(current, nl), axes=1)

    def start(self, currents: np.ndarray, values: np.ndarray) -> list[float]:
        """Coefficients fitted to per-current values (least squares; a start for the fit)."""
        if currents.size < len(self.suffixes):
            raise InputError(f"law {self.form!r} has {len(self.suffixes)} coefficients but the fit "
                             f"has {currents.size} current(s)")
        if self.form != "exp":
            return [float(v) for v in np.polynomial.polynomial.polyfit(currents, values, self.degree)]
        best = None
        span = float(currents[-1] - currents[0]) or 1.0
        for i_s in span * np.array([0.1, 0.3, 1.0, 3.0]):
            w = self.weights(currents, {2: i_s}).T
            lin, res, *_ = np.linalg.lstsq(w, values, rcond=None)
            cost = float(np.sum((w @ lin - values) ** 2))
            if best is None or cost < best[0]:
                best = (cost, [float(lin[0]), float(lin[1]), float(i_s)])
        return best[1]


class FittedLaw:
    """A parameter's law in current with fitted coefficients, evaluated exactly.

    Parameters
    ----------
    name : str
        Parameter name.
    form : str
        One of :data:`FIT_LAWS`.
    coefficients : sequence of float
        In :attr:`LawForm.suffixes` order [SI, see :meth:`LawForm.coefficient_unit`].
    currents : tuple of float
        The fitted current range (lowest, highest) [A]; outside it the law refuses
        unless ``out_of_range`` asks otherwise.
    """

    def __init__(self, name: str, form: str, coefficients, currents) -> None:
        self.name = name
        self.form = LawForm(form)
        self.coefficients = np.asarray(coefficients, dtype=float)
        if self.coefficients.shape != (len(self.form.suffixes),) or not np.all(np.isfinite(self.coefficients)):
            raise InputError(f"parameter {name!r}: law {form!r} needs {len(self.form.suffixes)} finite "
                             f"coefficients, got {list(np.atleast_1d(coefficients))}")
        self.currents = np.array([float(currents[0]), float(currents[-1])])

    def __call__(self, current: np.ndarray | float, out_of_range: str = "refuse") -> np.ndarray:
        """Value(s) at ``current`` [A] (the same policies as :class:`CurrentLaw`)."""
        i = np.atleast_1d(np.asarray(current, dtype=float))
        i = _within_range(i, float(self.currents[0]), float(self.currents[1]), out_of_range)
        return np.asarray(self.form.value(i, self.coefficients), dtype=float)

    def to_dict(self) -> dict:
        """JSON-safe: ``{"form", "coefficients": {suffix: value}}``."""
        return {"form": self.form.form,
                "coefficients": dict(zip(self.form.suffixes, map(float, self.coefficients), strict=True))}
