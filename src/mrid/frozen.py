"""Deep immutability for tables and results: read-only arrays, read-only mappings, tuples.

A frozen dataclass stops ``r.values = ...`` but not ``r.values["alpha"][0] = 99`` or
``r.records.clear()``; :func:`freeze` turns a value's containers into read-only ones all
the way down, so a changed table or result can only be a new one.  :func:`thaw` is its
inverse (plain dicts, lists and writeable copies), for pickling and for building a changed
copy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np


def readonly_array(values: Any, dtype: Any = None) -> np.ndarray:
    """``values`` as a read-only array; a writeable input is copied, so no one else holds a
    writeable handle to the result's memory."""
    arr = np.asarray(values, dtype=dtype)
    if arr.flags.writeable or arr.base is not None:
        arr = arr.copy()
    arr.setflags(write=False)
    return arr


def freeze(value: Any) -> Any:
    """A deeply read-only version of ``value``.

    Mappings become :class:`types.MappingProxyType` over frozen values, lists and
    tuples tuples of frozen items, numpy arrays read-only copies
    (:func:`readonly_array`); everything else (numbers, strings, None, frozen
    dataclasses) is returned as it is.
    """
    if isinstance(value, Mapping):  # a proxy too: whoever holds the dict under it could change it
        return MappingProxyType({k: freeze(v) for k, v in value.items()})
    if type(value) in (list, tuple):  # exactly: a namedtuple (a tuple subclass) stays itself
        return tuple(freeze(v) for v in value)
    if isinstance(value, np.ndarray):
        return value if not value.flags.writeable and value.base is None else readonly_array(value)
    return value


def thaw(value: Any) -> Any:
    """The plain, mutable twin of :func:`freeze`'s output: dicts, lists, writeable copies."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if type(value) is tuple:
        return [thaw(v) for v in value]
    if isinstance(value, np.ndarray):
        return np.array(value)
    return value


def _unproxied(value: Any) -> Any:
    """``value`` with its read-only mappings as dicts (a mappingproxy cannot be pickled)."""
    if isinstance(value, Mapping):
        return {k: _unproxied(v) for k, v in value.items()}
    if type(value) is tuple:
        return tuple(_unproxied(v) for v in value)
    return value


def _rebuild(cls: type, fields: dict[str, Any]) -> Any:
    return cls(**fields)


class FrozenData:
    """Base of frozen dataclasses whose fields are frozen deeply (:func:`freeze`) on creation.

    Pickling (Dask ships results between processes) goes through the constructor, so an
    unpickled object is frozen again.
    """

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, f.name, freeze(getattr(self, f.name)))

    def __reduce__(self) -> tuple[Any, ...]:
        fields = {f.name: _unproxied(getattr(self, f.name))
                  for f in dataclasses.fields(self) if f.init}  # type: ignore[arg-type]
        return _rebuild, (type(self), fields)


class FrozenAttributes:
    """Base of classes that build themselves in ``__init__`` and are immutable after it.

    ``__init__`` ends with :meth:`_freeze` (the named attributes frozen deeply); from then
    on assigning or deleting an attribute raises
    :class:`dataclasses.FrozenInstanceError`.  Subclasses that hold mappings define
    ``__reduce__`` (a mappingproxy cannot be pickled).
    """

    def _freeze(self, *names: str) -> None:
        for name in names:
            object.__setattr__(self, name, freeze(getattr(self, name)))
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise dataclasses.FrozenInstanceError(
                f"cannot assign to field {name!r}: a {type(self).__name__} is immutable (a changed one is a new one)")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}: a {type(self).__name__} is immutable")
