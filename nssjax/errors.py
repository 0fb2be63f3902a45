"""nssjax's own exceptions.

Every message names the problem and says what to do about it. Input errors subclass
``ValueError`` too, so generic callers that catch ``ValueError`` keep working.
"""

from __future__ import annotations

__all__ = [
    "NssjaxError",
    "InvalidInputError",
    "BVHParseError",
    "DisconnectedVolumeError",
    "EmptyVolumeError",
    "TopologyNotFoundError",
    "CalibrationError",
    "DataNotFoundError",
]


class NssjaxError(Exception):
    """Base class of every error nssjax raises on purpose."""


class InvalidInputError(NssjaxError, ValueError):
    """An argument or file has the wrong type, shape, range or content."""


class BVHParseError(InvalidInputError):
    """A BVH file could not be read; carries the file and the 1-based line number."""

    def __init__(self, message: str, *, line: int | None = None, path: str | None = None):
        self.line = line
        self.path = path
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        prefix = (":".join(where) + ": ") if where else ""
        super().__init__(prefix + message)


class EmptyVolumeError(InvalidInputError):
    """A volume has no (or too few) occupied voxels for the stage that was asked for."""


class DisconnectedVolumeError(NssjaxError):
    """The neighbourhood graph of a volume has several connected components."""


class TopologyNotFoundError(NssjaxError):
    """The skeleton curve does not have the limb structure a stage needs."""


class CalibrationError(NssjaxError):
    """Camera calibration failed (board not found, too few usable views, bad files)."""


class DataNotFoundError(NssjaxError, FileNotFoundError):
    """A data file or folder that a function needs does not exist."""
