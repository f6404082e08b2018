"""Internal coordinates and starting values for the outer (nonlinear) search.

A model may re-parametrise some nonlinear parameters for the search
(:attr:`mrid.models.HysteresisModel.search`, e.g. Bouc-Wen's ``beta, gamma``
searched as ``log((beta+gamma) X^2), gamma/(beta+gamma)``); this module applies
those declarations to the fit's slots and never names a model.  Starting values come
from the model's start grid when it declares one, else from decades around the
defaults, so no hand-tuned start is needed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import product

import numpy as np

from ..exceptions import LoopFormatError
from .problem import Layout, PreparedRecord

Slot = tuple[str, int | None]


class Coordinates:
    """Map between the nonlinear parameter values (by slot) and the search vector u.

    Attributes
    ----------
    names : list of str
        Solver variable names, one per slot.
    labels : list of str
        What each coordinate is, in the user's parameter names (``@<current>A`` for
        a per-current slot): the names reports use.
    bounds, scales : list
        Bounds and typical magnitude of each coordinate.
    groups : list of (SearchTransform, list of int)
        The model's transforms applied, with the slot indices each one maps.
    """

    def __init__(self, layout: Layout, slots: list[Slot], records: list[PreparedRecord],
                 currents: Sequence[float] | None = None):
        self.layout = layout
        self.slots = slots
        self.x_scale = float(np.median([r.amplitude for r in records]))
        self.names, self.labels, self.bounds, self.scales = [], [], [], []
        for name, g in slots:
            spec = layout.specs[name]
            self.names.append(name if g is None else f"{name}_{g}")
            self.labels.append(_at(name, g, currents))
            self.bounds.append((float(spec.lower), float(spec.upper)))
            self.scales.append(float(spec.scale) if spec.scale else 1.0)
        self.groups = []
        index = {s: k for k, s in enumerate(slots)}
        for tr in layout.model_class.search:
            if not all(p in layout.nonlinear for p in tr.params):
                continue
            sharing = {p in layout.shared for p in tr.params}
            if len(sharing) != 1:
                continue
            for g in [None] if sharing.pop() else range(layout.n_groups):
                idx = [index[(p, g)] for p in tr.params]
                for k, coord, label, b, sc in zip(idx, tr.coordinates, tr.labels,
                                                  tr.bounds(layout.specs, self.x_scale), tr.scales,
                                                  strict=True):
                    self.names[k] = coord if g is None else f"{coord}_{g}"
                    self.labels[k] = _at(label, g, currents)
                    self.bounds[k], self.scales[k] = b, sc
                self.groups.append((tr, idx))
        for label, (lo, hi) in zip(self.labels, self.bounds, strict=True):
            if not lo < hi:  # the records' scale is beyond what the parameter bounds can fit
                raise LoopFormatError(
                    f"model {layout.model_class.name!r}: no admissible {label} for these records (search "
                    f"interval [{lo:.4g}, {hi:.4g}] is empty at the records' displacement amplitude "
                    f"{self.x_scale:.4g}, outside what the parameters' bounds can fit; wrong units?)")

    def to_values(self, u: np.ndarray) -> dict[Slot, float]:
        """Nonlinear parameter values (natural units) from the search vector."""
        vals = [float(x) for x in u]
        for tr, idx in self.groups:
            for k, v in zip(idx, tr.to_values([vals[k] for k in idx], self.x_scale), strict=True):
                vals[k] = v
        return dict(zip(self.slots, vals, strict=True))

    def from_values(self, vals: Mapping[Slot, float]) -> np.ndarray:
        """Search vector from natural values (inverse of :meth:`to_values`)."""
        u = [float(vals[s]) for s in self.slots]
        for tr, idx in self.groups:
            for k, c in zip(idx, tr.from_values([u[k] for k in idx], self.x_scale), strict=True):
                u[k] = c
        return np.array(u)

    def valid_start(self, vals: Mapping[Slot, float]) -> dict[Slot, float]:
        """Values the inverse map accepts (e.g. a positive beta + gamma)."""
        out = dict(vals)
        for tr, idx in self.groups:
            keys = [self.slots[k] for k in idx]
            out.update(zip(keys, tr.valid_start([out[s] for s in keys]), strict=True))
        return out

    def step_reference(self, slot: Slot, theta: Mapping[Slot, float]) -> float:
        """Lower limit of the finite-difference step reference of a slot [its unit]."""
        k = self.slots.index(slot)
        for tr, idx in self.groups:
            if k in idx:
                return tr.difference_reference([theta[self.slots[j]] for j in idx])
        return 0.0


def _at(name: str, group: int | None, currents: Sequence[float] | None) -> str:
    if group is None:
        return name
    return f"{name}@{currents[group]:g}A" if currents is not None else f"{name}_{group}"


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
    the other parameters at their declared defaults.  When the model declares a
    search transform whose parameters an override set leaves open, the start is
    crossed with the transform's grid (the same grid point for every current);
    models without one get decades around their defaults (:func:`_decade_grid`).
    """
    layout = coords.layout
    sets = [overrides] if overrides is None or isinstance(overrides, Mapping) else list(overrides)
    starts = []
    for ov in sets:
        ov = ov or {}
        base = {(name, g): _value(ov, name, g, float(layout.specs[name].default)) for name, g in coords.slots}
        u_base = coords.from_values(coords.valid_start(base))
        if not coords.groups:
            starts += _decade_grid(coords, u_base, ov)
            continue
        open_groups = {}  # transform -> slot indices of all its groups, when left open
        for tr, idx in coords.groups:
            if not all(p in ov for p in tr.params):
                open_groups.setdefault(id(tr), (tr, []))[1].append(idx)
        if not open_groups:
            starts.append(u_base)
            continue
        axes = [[(idxs, point) for point in tr.grid([coords.bounds[k] for k in idxs[0]])]
                for tr, idxs in open_groups.values()]
        for combo in product(*axes):
            u = u_base.copy()
            for idxs, point in combo:
                for idx in idxs:
                    u[idx] = point
            starts.append(u)
    return starts


#: factors tried around a positive default of a nonlinear parameter (models without a start grid)
DECADES = (0.01, 0.1, 1.0, 10.0, 100.0)
MAX_GRID = 125


def _decade_grid(coords: Coordinates, u_base: np.ndarray, ov: Mapping[str, object]) -> list[np.ndarray]:
    """Starts over decades of each positive nonlinear parameter not given a start (the same
    decade at every current for one fitted per current).

    Scales such as Dahl's sigma [1/m] or the tanh model's beta [s/m] depend on the
    data's units and amplitude; trying their default times 10^-2 ... 10^2 finds the
    right decade without hand tuning (the linear parameters are solved exactly anyway).
    """
    axes: dict[str, tuple[list[int], float]] = {}  # a per-current parameter: the same decade at every current
    for k, (name, _) in enumerate(coords.slots):
        spec = coords.layout.specs[name]
        centre = spec.default if spec.default > 0 else spec.scale  # a zero default: decades of the scale
        if name not in ov and centre > 0 and spec.lower >= 0:
            axes.setdefault(name, ([], centre))[0].append(k)
    starts = [u_base]
    for idx, centre in axes.values():
        grown = []
        for u in starts:
            for f in DECADES:
                v = u.copy()
                for k in idx:
                    lo, hi = coords.bounds[k]
                    v[k] = min(max(centre * f, lo), hi)
                grown.append(v)
        if len(grown) > MAX_GRID:
            break
        starts = grown
    return starts


def search_point(coords: Coordinates, values: Mapping[str, float]) -> list[float]:
    """One current group's nonlinear model parameters in the model's search coordinates.

    Parameters of a model search transform (Bouc-Wen's beta, gamma) become its
    coordinates (``log((beta+gamma) X^2)``, ``gamma/(beta+gamma)``) over their scales,
    the others their value over the declared scale; gauge-fixed and linear
    parameters are left out.  Measured in these units, distances between parameter
    sets say how different the loops are, which raw values do not (a gamma of 4e10
    with beta = -0.999 gamma is the loop of gamma = 2e7 with beta = gamma).
    """
    layout = coords.layout
    model = layout.model_class
    names = [n for n in model.parameter_names() if n not in model.linear and n not in layout.fixed]
    out: list[float] = []
    done: set[str] = set()
    for tr in model.search:
        if all(p in names for p in tr.params):
            u = tr.from_values([values[p] for p in tr.params], coords.x_scale)
            out += [c / s for c, s in zip(u, tr.scales, strict=True)]
            done |= set(tr.params)
    return out + [values[n] / (layout.specs[n].scale or 1.0) for n in names if n not in done]


def project_start(coords: Coordinates, reference: Mapping[str, np.ndarray], starts: Sequence[np.ndarray]
                  ) -> np.ndarray:
    """The search vector of a tied or lawed fit closest to an unconstrained fit's values.

    ``reference``: every nonlinear model parameter's value at every current group
    (the fit without ties and laws) [SI].  The distance is measured in the model's
    search coordinates (:func:`search_point`), not in raw values: a tie or law then
    keeps what the loops determine (the yield displacement, from beta + gamma) rather
    than a value the unconstrained fit left unidentified (gamma alone when beta
    tends to -gamma), and a law is fitted to the coordinates (log(beta + gamma):
    values spanning decades weigh alike).  No model is evaluated.  A least-squares
    search runs from each of ``starts``; the closest end point is returned (a start
    itself when nothing comes closer).
    """
    from scipy.optimize import least_squares

    layout = coords.layout
    if not coords.names:
        return starts[0]
    target = np.concatenate([search_point(coords, {n: float(v[g]) for n, v in reference.items()})
                             for g in range(layout.n_groups)])

    def residual(u: np.ndarray) -> np.ndarray:
        theta = coords.to_values(u)
        with np.errstate(all="ignore"):
            r = np.concatenate([search_point(coords, layout.nonlinear_for_group(theta, g))
                                for g in range(layout.n_groups)]) - target
        return np.where(np.isfinite(r), r, 1e6)  # a tie or law that cannot be evaluated: a wall

    lo, hi = (np.array(b, dtype=float) for b in zip(*coords.bounds, strict=True))
    best = None
    for u0 in starts:
        u0 = np.clip(u0, lo, hi)
        r0 = residual(u0)
        # no relative-cost stop: coordinates a tie holds (gamma/(beta+gamma) = 0.5 against the free
        # fit's 1000) leave a large constant residual that would end the search at once
        sol = least_squares(residual, u0, bounds=(lo, hi), x_scale="jac", method="trf", ftol=None,
                            xtol=1e-12, gtol=1e-12, max_nfev=200 * (u0.size + 1))
        for cost, u in ((0.5 * float(r0 @ r0), u0), (float(sol.cost), sol.x)):
            if best is None or cost < best[0]:
                best = (cost, u)
    return best[1]
