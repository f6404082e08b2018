"""Nested fits: a fit with more freedom starts from its own special case and never ends above it.

A fit that frees a nonlinear parameter the model shares across currents (Dahl's sigma
per current, ``per_current=["sigma"]``; or a law in current on it, ``laws={"sigma":
"linear"}``) contains the fit with that parameter shared: the same values at every
current (a law with its higher coefficients at 0) give the same loops.  Its optimum
can then never lie above the shared fit's, but its search can: the start grid crosses
per-current values only with themselves, and from the model's default start a
per-current sigma of 20 000 1/m was never found (17 % NRMSE against the shared fit's
0.96 %).  So such a fit first fits the special case, starts from it (besides its own
starts), and at the end keeps the special case's point, with a warning, if its search
ended above it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .problem import Layout

#: relative cost margin above the special case's cost at which a fit falls back to it
ABOVE_RTOL = 1e-9


def freed_parameters(layout: Layout) -> list[str]:
    """Nonlinear parameters the model shares across currents that this fit frees (per
    current or by a law in current); [] with one current."""
    model = layout.model_class
    if layout.n_groups < 2:
        return []
    return [p.name for p in model.parameters
            if not p.per_current and p.name not in model.linear and p.name not in layout.fixed
            and p.name not in layout.ties and (p.name in layout.laws or p.name not in layout.shared)]


def simpler_options(layout: Layout, freed: Sequence[str], shared: Sequence[str] | None,
                    per_current: Sequence[str] | None, laws: Mapping[str, str]) -> dict[str, Any]:
    """The fit options of the special case: the ``freed`` parameters shared again."""
    gone = set(freed)
    return {"shared": None if shared is None else sorted(set(shared) | gone),
            "per_current": [n for n in (per_current or ()) if n not in gone] or None,
            "laws": {n: f for n, f in laws.items() if n not in gone}}


def start_from(parent: Any, layout: Layout) -> dict[str, Any]:
    """Start overrides (name -> one value per current, law coefficients by name) that put
    the fit on the special case's optimum (``parent``: its :class:`FitResult`)."""
    out: dict[str, Any] = {n: np.asarray(v, dtype=float) for n, v in parent.values.items()
                           if n not in layout.fixed and n not in layout.model_class.linear}
    for n, law in layout.laws.items():
        if n in out:
            out.update(zip(layout.law_coefficients[n], law.start(layout.currents, out[n]), strict=True))
    return out


def above_note(freed: Sequence[str], cost: float, parent_cost: float) -> str:
    """The warning of a fit that ended above its special case and keeps that case's point."""
    return (f"the search ended above the fit with {', '.join(freed)} shared across currents (sum of NRMSE^2 "
            f"{cost:.6g} > {parent_cost:.6g}), which this fit contains: it keeps that fit's values; "
            "more starts (--starts N) or a start (--start NAME=VALUE) may find a better optimum")
