"""Parameters derived inside the fit: ties to expressions of others, and laws in current.

A **tie** (``constraints={"gamma": "beta"}``, ``mrid fit --constrain gamma=beta``)
holds a nonlinear parameter at an expression of other nonlinear parameters, written
in lmfit's constraint language (``Parameter(expr=...)``), evaluated by asteval as lmfit
does, but with a symbol table of :data:`TIE_FUNCTIONS` only: arithmetic (``+ - * / **``,
unary minus), numbers, the parameters and those math functions and constants; no
builtins (``open``, ``print``, ...), attributes, subscripts, comprehensions or
assignments.  It is evaluated at every current from the values there.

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

#: the functions and constants a tie's expression may use (docs/fitting.md lists them)
TIE_FUNCTIONS: dict[str, object] = {
    "abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "log10": np.log10,
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "arcsin": np.arcsin, "arccos": np.arccos,
    "arctan": np.arctan, "arctan2": np.arctan2, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh,
    "min": np.minimum, "max": np.maximum, "pi": np.pi, "e": np.e,
}

_FUNCTION_NAMES = ", ".join(n for n, f in TIE_FUNCTIONS.items() if callable(f))

#: the only syntax a tie's expression may use (Python ast node classes)
_TIE_SYNTAX = frozenset({"Module", "Expr", "BinOp", "UnaryOp", "Call", "Constant", "Name", "Load",
                         "Add", "Sub", "Mult", "Div", "Pow", "USub", "UAdd"})
#: the same, as asteval node names
_TIE_NODES = frozenset({"module", "expr", "binop", "unaryop", "call", "constant", "name", "interrupt"})


def tie_interpreter() -> object:
    """An asteval Interpreter whose symbol table holds :data:`TIE_FUNCTIONS` and nothing else.

    asteval's default table has ``open``, ``print`` and much of numpy; a tie is
    arithmetic on parameters, so everything else is left out (``open(...)`` is then an
    unknown name, not a call).
    """
    from asteval import Interpreter
    from asteval.asteval import ALL_NODES

    interp = Interpreter(symtable=dict(TIE_FUNCTIONS), use_numpy=False, minimal=True,
                         config={node: node in _TIE_NODES for node in ALL_NODES})
    interp.symtable.pop("print", None)  # asteval adds its printer to any table
    interp.readonly_symbols = set(TIE_FUNCTIONS)
    return interp


@dataclass(frozen=True)
class Tie:
    """One parameter tied to an expression of others (lmfit's ``expr``)."""

    name: str
    expr: str
    names: tuple[str, ...]

    @classmethod
    def parse(cls, name: str, expr: str, allowed: set[str]) -> Tie:
        """Check the expression's syntax and the names it uses (parameters in ``allowed``)."""
        import ast

        from asteval import get_ast_names

        interp = tie_interpreter()
        try:
            node = interp.parse(expr)
        except (SyntaxError, ValueError, RecursionError, MemoryError):
            node = None
        if node is None or interp.error:
            raise InputError(f"constraint {name}={expr!r}: not a valid expression")
        syntax = sorted({type(n).__name__ for n in ast.walk(node)} - _TIE_SYNTAX)
        if syntax:
            raise InputError(f"constraint {name}={expr!r}: uses {', '.join(syntax)}; a tie is arithmetic "
                             f"(+ - * / **) on parameters, numbers and the functions {_FUNCTION_NAMES}")
        text = [n.value for n in ast.walk(node) if isinstance(n, ast.Constant)
                and (isinstance(n.value, bool) or not isinstance(n.value, int | float))]
        if text:
            raise InputError(f"constraint {name}={expr!r}: {text[0]!r} is not a real number")
        called = {n.func.id for n in ast.walk(node) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        unknown = sorted(called - {n for n, f in TIE_FUNCTIONS.items() if callable(f)})
        if unknown:
            raise InputError(f"constraint {name}={expr!r}: {', '.join(map(repr, unknown))} is not one of the "
                             f"functions a tie may call ({_FUNCTION_NAMES})")
        used = tuple(sorted(n for n in set(get_ast_names(node)) if n not in interp.symtable))
        bad = [n for n in used if n not in allowed]
        if bad:
            raise InputError(f"constraint {name}={expr!r}: {', '.join(map(repr, bad))} is not a free "
                             f"nonlinear parameter (allowed: {', '.join(sorted(allowed))})")
        return cls(name, expr, used)

    def __post_init__(self) -> None:
        interp = tie_interpreter()  # one per tie: parsed once, run at every evaluation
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
        try:
            return float(out)
        except (TypeError, ValueError, OverflowError):  # e.g. a function of the wrong arity's result
            return float("nan")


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
