"""Parameters derived inside the fit: ties to expressions of others, and laws in current.

A **tie** (``constraints={"gamma": "beta"}``, ``mrid fit --constrain gamma=beta``)
holds a nonlinear parameter at an expression of other nonlinear parameters, written
in lmfit's constraint language (``Parameter(expr=...)``: Python arithmetic and
numpy's functions, evaluated by asteval as lmfit does).  It is evaluated at every
current from the values there.

A **law** (``laws={"alpha": "poly2"}``, ``mrid fit --law alpha=poly2``) makes a
parameter a function of the current whose coefficients are the fitted parameters
(:class:`mrid.current_laws.LawForm`).  A law on a linear parameter keeps it linear:
its linear coefficients are solved by variable projection through the law's basis
(the design column times ``I**k``), and only an ``exp`` law's rate current becomes
a search coordinate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..current_laws import LawForm
from ..exceptions import InputError
from ..models.base import ParameterSpec


@dataclass(frozen=True)
class Tie:
    """One parameter tied to an expression of others (lmfit's ``expr``)."""

    name: str
    expr: str
    names: tuple[str, ...]

    @classmethod
    def parse(cls, name: str, expr: str, allowed: set[str]) -> Tie:
        """Check the expression's syntax and the names it uses (parameters in ``allowed``)."""
        from asteval import Interpreter, get_ast_names

        interp = Interpreter()
        try:
            node = interp.parse(expr)
        except SyntaxError:
            node = None
        if node is None or interp.error:
            raise InputError(f"constraint {name}={expr!r}: not a valid expression")
        used = tuple(sorted(n for n in set(get_ast_names(node)) if n not in interp.symtable))
        bad = [n for n in used if n not in allowed]
        if bad:
            raise InputError(f"constraint {name}={expr!r}: {', '.join(map(repr, bad))} is not a free "
                             f"nonlinear parameter (allowed: {', '.join(sorted(allowed))})")
        return cls(name, expr, used)

    def __post_init__(self) -> None:
        from asteval import Interpreter

        interp = Interpreter()  # one per tie: parsed once, run at every evaluation
        object.__setattr__(self, "_interp", interp)
        object.__setattr__(self, "_node", interp.parse(self.expr))

    def evaluate(self, values: Mapping[str, float]) -> float:
        """The tied value from the values of the names it uses (NaN when it cannot be evaluated)."""
        interp = self._interp  # type: ignore[attr-defined]
        interp.symtable.update({n: float(values[n]) for n in self.names})
        interp.error = []
        with np.errstate(all="ignore"):
            out = interp.run(self._node, with_raise=False)  # type: ignore[attr-defined]
        if interp.error or out is None:
            return float("nan")
        return float(out)


def law_coefficient_specs(name: str, law: LawForm, spec: ParameterSpec,
                          currents: np.ndarray, linear_param: bool) -> list[tuple[ParameterSpec, bool]]:
    """(spec, enters linearly) of each coefficient of ``name``'s law.

    Polynomial coefficients and ``exp``'s ``p0``, ``p1`` are unbounded (the fit
    checks the law's values against the parameter's bounds at every current); the
    ``exp`` rate current ``Is`` is bounded to [1e-3, 1e3] times the current span.
    """
    span = float(currents[-1] - currents[0]) or 1.0
    top = float(np.max(np.abs(currents))) or 1.0
    out = []
    for k, (suffix, is_lin) in enumerate(zip(law.suffixes, law.linear, strict=True)):
        unit = law.coefficient_unit(k, spec.unit)
        if law.form == "exp" and k == 2:
            s = ParameterSpec(f"{name}_{suffix}", "A", 0.5 * span, 1e-3 * span, 1e3 * span, span, False,
                              f"rate current of the saturating law of {name}")
        else:
            power = 0 if law.form == "exp" else k
            default = spec.default if k == 0 else 0.0
            s = ParameterSpec(f"{name}_{suffix}", unit, default, -np.inf, np.inf,
                              spec.scale / top**power, False, f"coefficient {suffix} of the law of {name}")
        out.append((s, is_lin and linear_param))
    return out
