"""Every name of the public API (mrid/__init__.py) is typed: parameters and return values annotated.

mypy (run by .ci/run) then checks callers against these signatures; this test keeps the
signatures complete, including for names a later change adds to the API.
"""

from __future__ import annotations

import importlib
import inspect

import mrid


def _missing(qualname: str, func) -> list[str]:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature
        return []
    out = [f"{qualname}({name})" for name, p in sig.parameters.items()
           if name not in ("self", "cls") and p.annotation is inspect.Parameter.empty]
    if sig.return_annotation is inspect.Signature.empty and not qualname.endswith(".__init__"):
        out.append(f"{qualname} -> ?")
    return out


def _public_api():
    for name, module in mrid._EXPORTS.items():
        yield name, getattr(importlib.import_module(module), name)


def test_every_public_function_and_method_is_annotated():
    missing = []
    for name, obj in _public_api():
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr != "__init__":
                    continue
                if isinstance(member, classmethod | staticmethod):
                    member = member.__func__
                if inspect.isfunction(member):
                    missing += _missing(f"{name}.{attr}", member)
                elif isinstance(member, property) and member.fget is not None:
                    missing += [f"{name}.{attr} (property)"] if _missing(attr, member.fget) else []
        elif callable(obj):
            missing += _missing(name, obj)
    assert missing == []


def test_the_check_sees_a_missing_annotation():
    def untyped(a, b: int):
        return a

    assert _missing("untyped", untyped) == ["untyped(a)", "untyped -> ?"]
