"""Declarative constraints on settings fields, checked in one place (as scikit-learn declares
``_parameter_constraints``): a settings class lists ``_constraints = {"field": Real(0, 1), ...}``
and calls :func:`validate` in ``__post_init__``; the error names the class, the field, the rule
and the value."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .errors import InvalidInputError

__all__ = ["Boolean", "Constraint", "Integer", "OneOf", "Real", "validate"]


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
    """A finite real number (not a bool) within optional bounds; ``none=True`` also admits None."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    none: bool = False

    def ok(self, value) -> bool:
        if value is None:
            return self.none
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return not (self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi))

    def describe(self) -> str:
        return f"a number{_bounds(self.lo, self.hi, self.lo_open, self.hi_open)}" + (" or None" if self.none else "")


@dataclass(frozen=True)
class Integer(Constraint):
    """An integer (not a bool) within optional bounds."""

    lo: int | None = None
    hi: int | None = None
    none: bool = False

    def ok(self, value) -> bool:
        if value is None:
            return self.none
        if isinstance(value, bool) or not isinstance(value, int):
            return False
        return (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)

    def describe(self) -> str:
        return f"an integer{_bounds(self.lo, self.hi, False, False)}" + (" or None" if self.none else "")


@dataclass(frozen=True)
class Boolean(Constraint):
    """True or False."""

    def ok(self, value) -> bool:
        return isinstance(value, bool)

    def describe(self) -> str:
        return "True or False"


class OneOf(Constraint):
    """One of the listed values."""

    def __init__(self, *values):
        self.values = values

    def ok(self, value) -> bool:
        return any(value == v and type(value) is type(v) for v in self.values)

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


def validate(obj) -> None:
    """Check every field of ``obj`` listed in its class's ``_constraints``."""
    for name, rule in type(obj)._constraints.items():
        value = getattr(obj, name)
        if not rule.ok(value):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be {rule.describe()}, got {value!r}")
