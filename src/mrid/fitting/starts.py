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
