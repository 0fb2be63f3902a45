"""Read-only results that travel between processes.

``FrozenMap``: a read-only mapping (``timings``, ``info``) that pickles with the standard
library, unlike ``types.MappingProxyType``. ``pickles_read_only``: a class decorator for the
frozen result dataclasses (``Result``, ``Motion``, ``Embedding``) so that their read-only numpy
arrays come back read-only from ``pickle.loads`` at any protocol (protocols below 5, the
default of Python 3.11-3.13, restore every array writable).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, TypeVar

import numpy as np

__all__ = ["FrozenMap", "pickles_read_only"]


class FrozenMap(Mapping):
    """An immutable ``str -> value`` mapping: ``m["total"]``, ``m.get(...)``, ``dict(m)``; no item
    assignment, no ``update``; equal to any mapping with the same items; pickles."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping | None = None, /, **kwargs: Any) -> None:
        data = dict(items or {}, **kwargs)
        object.__setattr__(self, "_items", data)

    def __getitem__(self, key):
        return self._items[key]

    def __iter__(self) -> Iterator:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key) -> bool:
        return key in self._items

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __delattr__(self, name):
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __eq__(self, other) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other.items())

    def __hash__(self) -> int:
        return hash(frozenset(self._items.items()))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._items!r})"

    def __reduce__(self):
        return (FrozenMap, (dict(self._items),))


def _read_only_arrays(obj, out: list, seen: set) -> None:
    """Collect (depth first) every read-only ndarray reachable from ``obj`` through the attributes
    of objects, tuples, lists and mappings."""
    if id(obj) in seen or obj is None or isinstance(obj, (str, bytes, int, float, complex, bool, type)):
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        if not obj.flags.writeable and obj.dtype != object:
            out.append(obj)
        return
    if isinstance(obj, (tuple, list, set, frozenset)):
        for x in obj:
            _read_only_arrays(x, out, seen)
    elif isinstance(obj, Mapping):
        for x in obj.values():
            _read_only_arrays(x, out, seen)
    else:
        state = getattr(obj, "__dict__", None)
        if isinstance(state, dict):
            for x in state.values():
                _read_only_arrays(x, out, seen)
        for name in getattr(type(obj), "__slots__", ()):
            _read_only_arrays(getattr(obj, name, None), out, seen)


_T = TypeVar("_T", bound=type)


def pickles_read_only(cls: _T) -> _T:
    """Give a frozen dataclass (no ``__slots__``) a pickled state that names its read-only arrays,
    nested ones included, so that loading sets them read-only again (pickle's memo makes the names
    the very arrays the fields hold)."""

    def __getstate__(self):
        arrays: list = []
        _read_only_arrays(self, arrays, set())
        return (dict(self.__dict__), tuple(arrays))

    def __setstate__(self, state) -> None:
        fields, arrays = state
        self.__dict__.update(fields)  # a frozen dataclass blocks setattr, not its __dict__
        for a in arrays:
            a.flags.writeable = False

    cls.__getstate__ = __getstate__
    cls.__setstate__ = __setstate__
    return cls
