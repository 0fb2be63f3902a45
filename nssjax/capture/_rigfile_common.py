"""What the readers and writers of other tools' rig files (:mod:`nssjax.capture.rigfiles`) share:
the files' length units, and the rig made of a file's cameras."""

from __future__ import annotations

from pathlib import Path

from ..errors import InvalidInputError
from .cameras import Camera, Rig

UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


def _unit_mm(unit: str, where: str) -> float:
    if unit not in UNITS_MM:
        raise InvalidInputError(f"{where}: unknown length unit {unit!r}; use one of {', '.join(UNITS_MM)}")
    return UNITS_MM[unit]


def _make_rig(p: Path, cams: list[Camera]) -> Rig:
    if not cams:
        raise InvalidInputError(f"{p}: no cameras in this file")
    try:
        return Rig(tuple(cams))
    except InvalidInputError as exc:
        raise InvalidInputError(f"{p}: {exc}") from exc
