"""Internal coordinates and starting values for the outer (nonlinear) search.

Bouc-Wen-type models (any model with ``beta`` and ``gamma``) are searched in
``log(beta + gamma)`` and ``gamma / (beta + gamma)``: the first sets the yield
displacement sqrt(A/(beta+gamma)) and spans decades, the second the loop shape,
bounded in [0, RATIO_MAX] (gamma >= 0, beta + gamma > 0; above 1 beta is negative).  Starting values come from a coarse
grid over both, scaled by the measured amplitude X, so no hand-tuned start is
needed: the yield displacement is tried from 3 X down to X/1000.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .problem import Layout, PreparedRecord

Slot = tuple[str, int | None]

#: largest gamma/(beta+gamma) searched (beta down to -0.999 gamma: the UTFSM damper goes there)
RATIO_MAX = 1e3
#: shape ratios gamma/(beta+gamma) of the start grid
GRID_RATIOS = (0.0, 0.25, 0.5, 0.75, 1.0, 2.0, 5.0)


class Coordinates:
    """Map between the nonlinear parameter values (by slot) and the search vector u."""

    def __init__(self, layout: Layout, slots: list[Slot], records: list[PreparedRecord]):
        self.layout = layout
        self.slots = slots
        self.pair = "beta" in layout.nonlinear and "gamma" in layout.nonlinear
        amps = np.array([r.amplitude for r in records])
        self.x_scale = float(np.median(amps))
        self.names: list[str] = []
        self.bounds: list[tuple[float, float]] = []
        self.scales: list[float] = []
        for name, g in slots:
            tag = "" if g is None else f"_{g}"
            spec = layout.specs[name]
            if self.pair and name == "beta":
                # log of (beta+gamma)*X^2: yield displacement from 1000 X to X/1e5
                self.names.append(f"log_bsum{tag}")
                top = min(float(spec.upper) + float(layout.specs["gamma"].upper), 1e12 / self.x_scale**2)
                self.bounds.append((math.log(1e-6), math.log(top * self.x_scale**2 * (1 - 1e-12))))
                self.scales.append(1.0)
            elif self.pair and name == "gamma":
                # gamma/(beta+gamma): 0..1 for beta >= 0, above 1 for -gamma < beta < 0
                self.names.append(f"gamma_ratio{tag}")
                lo_beta = float(layout.specs["beta"].lower)
                self.bounds.append((0.0, 1.0 if lo_beta >= 0 else RATIO_MAX))
                self.scales.append(0.1)
            else:
                self.names.append(f"{name}{tag}")
                lo = -np.inf if spec.lower is None else float(spec.lower)
                hi = np.inf if spec.upper is None else float(spec.upper)
                self.bounds.append((lo, hi))
                self.scales.append(float(spec.scale) if spec.scale else 1.0)

    def to_values(self, u: np.ndarray) -> dict[Slot, float]:
        """Nonlinear parameter values (natural units) from the search vector."""
        vals: dict[Slot, float] = {}
        for (name, g), x in zip(self.slots, u, strict=True):
            vals[(name, g)] = float(x)
        if self.pair:
            for name, g in self.slots:
                if name == "beta":
                    bsum = math.exp(vals[("beta", g)]) / self.x_scale**2
                    ratio = vals[("gamma", g)]
                    vals[("beta", g)] = bsum * (1.0 - ratio)
                    vals[("gamma", g)] = bsum * ratio
        return vals

    def from_values(self, vals: Mapping[Slot, float]) -> np.ndarray:
        """Search vector from natural values (inverse of :meth:`to_values`)."""
        u = []
        for name, g in self.slots:
            if self.pair and name == "beta":
                bsum = vals[("beta", g)] + vals[("gamma", g)]
                u.append(math.log(max(bsum, 1e-300) * self.x_scale**2))
            elif self.pair and name == "gamma":
                bsum = vals[("beta", g)] + vals[("gamma", g)]
                u.append(min(max(vals[("gamma", g)] / bsum, 0.0), RATIO_MAX))
            else:
                u.append(float(vals[(name, g)]))
        return np.array(u)


def _value(overrides: Mapping[str, object], name: str, group: int | None, default: float) -> float:
    """An override for one slot: a scalar, or one value per current group."""
    if name not in overrides:
        return default
    v = np.asarray(overrides[name], dtype=float)
    if v.ndim == 0:
        return float(v)
    return float(v[0] if group is None else v[group])


def candidate_starts(coords: Coordinates, records: list[PreparedRecord],
                     overrides: Mapping[str, object] | Sequence[Mapping[str, object]] | None = None
                     ) -> list[np.ndarray]:
    """Starting vectors for the outer search.

    Each override set (name -> scalar, or one value per current) gives one start,
    the other parameters at their declared defaults.  When an override set leaves
    the Bouc-Wen pair (beta, gamma) open, it is crossed with a grid: yield
    displacement sqrt(1/(beta+gamma)) from 3 X to X/1000, shape ratio
    gamma/(beta+gamma) in :data:`GRID_RATIOS`.
    """
    layout = coords.layout
    sets = [overrides] if overrides is None or isinstance(overrides, Mapping) else list(overrides)
    ratio_hi = max((hi for n, (_, hi) in zip(coords.names, coords.bounds, strict=True)
                    if n.startswith("gamma_ratio")), default=1.0)
    starts = []
    for ov in sets:
        ov = ov or {}
        base: dict[Slot, float] = {}
        for name, g in coords.slots:
            base[(name, g)] = _value(ov, name, g, float(layout.specs[name].default))
        base = _with_pair(base, coords)
        u_base = coords.from_values(base)
        if not coords.pair:
            starts += _decade_grid(coords, u_base, ov)
            continue
        if "beta" in ov and "gamma" in ov:
            starts.append(u_base)
            continue
        for log_bx2 in np.linspace(math.log(0.1), math.log(1e6), 15):
            for ratio in (r for r in GRID_RATIOS if r <= ratio_hi):
                u = [log_bx2 if name == "beta" else ratio if name == "gamma" else value
                     for (name, _), value in zip(coords.slots, u_base, strict=True)]
                starts.append(np.array(u))
    return starts


#: factors tried around a positive default of a nonlinear parameter (models without the Bouc-Wen pair)
DECADES = (0.01, 0.1, 1.0, 10.0, 100.0)
MAX_GRID = 125


def _decade_grid(coords: Coordinates, u_base: np.ndarray, ov: Mapping[str, object]) -> list[np.ndarray]:
    """Starts over decades of each positive, shared nonlinear parameter not given a start.

    Scales such as Dahl's sigma [1/m] or the tanh model's beta [s/m] depend on the
    data's units and amplitude; trying their default times 10^-2 ... 10^2 finds the
    right decade without hand tuning (the linear parameters are solved exactly anyway).
    """
    axes = []
    for k, (name, g) in enumerate(coords.slots):
        spec = coords.layout.specs[name]
        centre = spec.default if spec.default > 0 else spec.scale  # a zero default: decades of the scale
        if g is None and name not in ov and centre > 0 and spec.lower >= 0:
            axes.append((k, centre))
    starts = [u_base]
    for k, centre in axes:
        grown = []
        lo, hi = coords.bounds[k]
        for u in starts:
            for f in DECADES:
                v = u.copy()
                v[k] = min(max(centre * f, lo), hi)
                grown.append(v)
        if len(grown) > MAX_GRID:
            break
        starts = grown
    return starts


def _with_pair(base: dict[Slot, float], coords: Coordinates) -> dict[Slot, float]:
    """Defaults with a valid (positive-sum) beta/gamma pair for the inverse map."""
    out = dict(base)
    if not coords.pair:
        return out
    for name, g in coords.slots:
        if name == "beta" and out[("beta", g)] + out[("gamma", g)] <= 0:
            out[("beta", g)] = 1.0
    return out
