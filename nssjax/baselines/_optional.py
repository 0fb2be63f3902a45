"""Optional dependencies of the baselines, imported when first used."""

from __future__ import annotations

import importlib
from types import ModuleType

from ..errors import NssjaxError

__all__ = ["MissingDependencyError", "require"]


class MissingDependencyError(NssjaxError, ImportError):
    """An optional package that a function needs is not installed."""


def require(module: str, package: str, what: str) -> ModuleType:
    """``import module``, or nssjax's error naming the package and the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{what} needs the optional package {package!r}: pip install {package} "
            "(or pip install 'nssjax[experiments]')"
        ) from exc
