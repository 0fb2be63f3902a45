"""Declarative constraints on settings fields, checked in one place (as scikit-learn declares
``_parameter_constraints``): a settings class lists ``_constraints = {"field": Real(0, 1), ...}``
and calls :func:`validate` in ``__post_init__``; the error names the class, the field, the rule
and the value (and the field's command-line option where the class lists it in ``_cli_flags``).

Numbers may be Python's or NumPy's scalars (``np.int64``, ``np.float32``); a bool is never a
number, and ``np.bool_`` counts as a bool."""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = ["AnyOf", "Boolean", "Constraint", "InstanceOf", "Integer", "OneOf", "Real", "validate"]

_INTEGERS = (int, np.integer)
_REALS = (int, float, np.integer, np.floating)
_BOOLS = (bool, np.bool_)


class Constraint:
    """A rule a field's value must satisfy."""

    def ok(self, value: Any) -> bool:
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError


def _bounds(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}"
    return ""


@dataclass(frozen=True)
class Real(Constraint):
    """A finite real number (not a bool; NumPy scalars too) within optional bounds; ``none=True``
    also admits None."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    none: bool = False

    def ok(self, value) -> bool:
        if value is None:
            return self.none
        if isinstance(value, _BOOLS) or not isinstance(value, _REALS) or not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return not (self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi))

    def describe(self) -> str:
        positive = self.lo == 0 and self.lo_open and self.hi is None
        what = "a positive number" if positive else f"a number{_bounds(self.lo, self.hi, self.lo_open, self.hi_open)}"
        return what + (" or None" if self.none else "")


@dataclass(frozen=True)
class Integer(Constraint):
    """An integer (not a bool; ``np.integer`` too) within optional bounds; ``none=True`` also
    admits None; ``whole_floats=True`` also a float of whole value (``25.0``), which the
    ``int(x)`` checks this replaced accepted."""

    lo: int | None = None
    hi: int | None = None
    none: bool = False
    whole_floats: bool = False

    def ok(self, value) -> bool:
        if value is None:
            return self.none
        if isinstance(value, _BOOLS):
            return False
        if not isinstance(value, _INTEGERS):
            whole = isinstance(value, float | np.floating) and math.isfinite(value) and float(value).is_integer()
            if not (self.whole_floats and whole):
                return False
        return (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)

    def describe(self) -> str:
        return f"an integer{_bounds(self.lo, self.hi, False, False)}" + (" or None" if self.none else "")


@dataclass(frozen=True)
class Boolean(Constraint):
    """True or False (``np.bool_`` too)."""

    def ok(self, value) -> bool:
        return isinstance(value, _BOOLS)

    def describe(self) -> str:
        return "True or False"


class OneOf(Constraint):
    """One of the listed values, of the same type (True is not 1; a ``str`` subclass such as
    ``np.str_`` counts as a ``str``)."""

    def __init__(self, *values):
        self.values = values

    def ok(self, value) -> bool:
        return any(
            value == v and (type(value) is type(v) or (isinstance(v, str) and isinstance(value, str)))
            for v in self.values
        )

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


class InstanceOf(Constraint):
    """An instance of ``cls`` (a class, a tuple of classes, or ``"module:Name"``, imported on the
    first check, for classes whose module the settings' module must not import early);
    ``what`` is how the error names it (default ``"a Name"``); ``none=True`` also admits None."""

    def __init__(self, cls, what: str | None = None, *, none: bool = False):
        self._cls = cls
        self.what = what
        self.none = none

    def _resolve(self):
        if isinstance(self._cls, str):
            module, _, name = self._cls.partition(":")
            self._cls = getattr(importlib.import_module(module), name)
        return self._cls

    def ok(self, value) -> bool:
        return self.none if value is None else isinstance(value, self._resolve())

    def describe(self) -> str:
        if self.what is None:
            cls = self._cls if isinstance(self._cls, tuple) else (self._resolve(),)
            self.what = " or ".join(f"a {c.__name__}" for c in cls)
        return self.what + (" or None" if self.none else "")


class AnyOf(Constraint):
    """A value that satisfies at least one of the given constraints."""

    def __init__(self, *rules: Constraint):
        self.rules = rules

    def ok(self, value) -> bool:
        return any(r.ok(value) for r in self.rules)

    def describe(self) -> str:
        return " or ".join(r.describe() for r in self.rules)


def validate(obj, *, qualified: bool = True) -> None:
    """Check every field of ``obj`` listed in its class's ``_constraints``, in their order; the
    error adds the field's option (``(--fps)``) where the class maps it in ``_cli_flags``, and
    starts with the bare field's name (``voxel_mm must be ...``) where ``qualified`` is False."""
    cls = type(obj)
    flags = getattr(cls, "_cli_flags", {})
    for name, rule in cls._constraints.items():
        value = getattr(obj, name)
        if not rule.ok(value):
            field = f"{cls.__name__}.{name}" if qualified else name
            flag = f" ({flags[name]})" if name in flags else ""
            raise InvalidInputError(f"{field}{flag} must be {rule.describe()}, got {value!r}")
