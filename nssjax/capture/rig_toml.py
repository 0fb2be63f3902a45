"""Pose2Sim / Anipose / FreeMoCap TOML calibrations: :func:`read_toml_rig` and :func:`write_toml_rig`.

*TOML* (Pose2Sim, aniposelib, FreeMoCap): one table per camera (any name but ``metadata``
and the board / volume tables Caliscope adds) with ``name``, ``size`` [width, height],
``matrix`` (3x3 K), ``distortions`` (k1 k2 p1 p2 [k3]), ``rotation`` (Rodrigues, world ->
camera), ``translation`` (world -> camera, in the file's ``unit``: Pose2Sim writes metres,
aniposelib the calibration board's unit), optional ``fisheye`` (only false is supported).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..io.atomic import atomic_open
from ._filestorage import existing_file
from ._rigfile_common import _make_rig, _unit_mm
from .cameras import Camera, Rig

__all__ = ["read_toml_rig", "write_toml_rig"]

# top-level TOML tables that are not cameras (Pose2Sim skips the same ones)
_NOT_CAMERAS = ("metadata", "capture_volume", "charuco", "checkerboard")


def _numbers(value, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A nested list of numbers (not booleans) of the given shape, as float64."""

    def flat(v):
        if isinstance(v, list):
            return [x for item in v for x in flat(item)]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise InvalidInputError(f"{where}: expected numbers, found {v!r}")
        return [float(v)]

    def shape_of(v):
        if not isinstance(v, list):
            return ()
        inner = {shape_of(item) for item in v}
        if not inner:
            return (0,)
        if len(inner) > 1 or "ragged" in inner:
            return "ragged"
        return (len(v), *inner.pop())

    got = shape_of(value)
    vals = flat(value)
    if got != shape:
        raise InvalidInputError(f"{where}: expected shape {shape}, got {got} ({value!r})")
    out = np.asarray(vals, dtype=np.float64).reshape(shape)
    if not np.all(np.isfinite(out)):
        raise InvalidInputError(f"{where}: numbers must be finite, got {value!r}")
    return out


def _toml_camera(p: Path, section: str, table: dict, mm: float) -> Camera:
    def key(k, required=True):
        if k not in table:
            if required:
                raise InvalidInputError(f"{p}: [{section}] has no '{k}'")
            return None
        return table[k]

    def where(k):
        return f"{p}: [{section}] '{k}'"

    if key("fisheye", required=False) not in (None, False):
        raise InvalidInputError(
            f"{where('fisheye')}: fisheye cameras are not supported (nssjax uses OpenCV's pinhole "
            "model); recalibrate with the pinhole model"
        )
    name = key("name", required=False)
    if name is None:
        name = section
    if not isinstance(name, str):
        raise InvalidInputError(f"{where('name')}: must be a string, got {name!r}")
    size = key("size", required=False)
    if size is not None:
        s = _numbers(size, (2,), where("size"))
        if np.any(s != np.round(s)) or np.any(s < 1):
            raise InvalidInputError(f"{where('size')}: must be whole pixels [width, height] > 0, got {size!r}")
        size = (int(s[0]), int(s[1]))
    K = _numbers(key("matrix"), (3, 3), where("matrix"))
    d = key("distortions")
    if not isinstance(d, list) or len(d) not in (4, 5):
        raise InvalidInputError(f"{where('distortions')}: expected 4 or 5 numbers (k1 k2 p1 p2 [k3]), got {d!r}")
    dist = _numbers(d, (len(d),), where("distortions"))
    rvec = _numbers(key("rotation"), (3,), where("rotation"))
    tvec = _numbers(key("translation"), (3,), where("translation")) * mm
    try:
        return Camera(K, dist, rvec, tvec, size, name=name)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{p}: [{section}]: {exc}") from exc


def read_toml_rig(path: str | os.PathLike, *, unit: str = "m") -> Rig:
    """Read a Pose2Sim / Anipose / FreeMoCap TOML calibration (see the module docstring).

    Args:
        unit: the file's length unit, ``"m"`` (Pose2Sim), ``"cm"`` or ``"mm"``; the rig's
            translations are in mm. A file written by nssjax records its unit in
            ``[metadata] length_unit``; a different ``unit`` raises rather than scale wrongly.
    """
    p = existing_file(path, "calibration file")
    mm = _unit_mm(unit, str(p))
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{p}: not a valid TOML file ({exc})") from exc
    meta = data.get("metadata")
    if isinstance(meta, dict) and "length_unit" in meta and meta["length_unit"] != unit:
        raise InvalidInputError(
            f"{p}: [metadata] 'length_unit' says {meta['length_unit']!r} but unit={unit!r} was asked; "
            f"read it with unit={meta['length_unit']!r}"
        )
    cams = [
        _toml_camera(p, section, table, mm)
        for section, table in data.items()
        if section not in _NOT_CAMERAS and isinstance(table, dict)
    ]
    return _make_rig(p, cams)


def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_list(values) -> str:
    return "[ " + ", ".join(repr(float(v)) for v in values) + "]"


def _dist_4_or_5(cam: Camera, where: str) -> np.ndarray:
    d = cam.dist
    if d.size == 0:
        return np.zeros(4)
    if d.size > 5:
        if np.any(d[5:] != 0):
            raise InvalidInputError(
                f"{where}: camera {cam.name!r} has {d.size} distortion coefficients; this format holds "
                "k1 k2 p1 p2 k3 only"
            )
        d = d[:5]
    return d


def write_toml_rig(path: str | os.PathLike, rig: Rig, *, unit: str = "m") -> Path:
    """Write a rig as a Pose2Sim / Anipose TOML calibration (translations in ``unit``), atomically.

    Tables are ``[cam_01]``, ``[cam_02]``, ... in rig order, each with the camera's ``name``; a
    ``[metadata]`` table records nssjax's version and the length unit. Cameras without an image
    size are written without ``size`` (Pose2Sim needs one: set it first).
    """
    from .. import __version__

    p = Path(path)
    mm = _unit_mm(unit, str(p))
    lines = []
    for i, cam in enumerate(rig, start=1):
        K = cam.K
        lines.append(f"[cam_{i:02d}]")
        lines.append(f"name = {_toml_str(cam.name)}")
        if cam.image_size is not None:
            lines.append(f"size = [ {cam.image_size[0]}, {cam.image_size[1]}]")
        rows = ", ".join(_toml_list(row) for row in K)
        lines.append(f"matrix = [ {rows}]")
        lines.append(f"distortions = {_toml_list(_dist_4_or_5(cam, str(p)))}")
        lines.append(f"rotation = {_toml_list(cam.rvec)}")
        lines.append(f"translation = {_toml_list(cam.tvec / mm)}")
        lines.append("fisheye = false")
        lines.append("")
    lines += [
        "[metadata]",
        "adjusted = false",
        "error = 0.0",
        f"written_by = {_toml_str('nssjax ' + __version__)}",
        f"length_unit = {_toml_str(unit)}",
        "",
    ]
    with atomic_open(p, "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(lines))
    return p
