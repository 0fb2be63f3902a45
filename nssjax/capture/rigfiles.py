"""Calibration files of other tools: Pose2Sim / Anipose / FreeMoCap TOML, Qualisys, EasyMocap.

Every reader returns a :class:`~nssjax.capture.cameras.Rig` in nssjax's conventions
(world -> camera ``x_cam = R X + t``, lengths in mm, OpenCV pixel centres and distortion).

- *TOML* (Pose2Sim, aniposelib, FreeMoCap): one table per camera (any name but ``metadata``
  and the board / volume tables Caliscope adds) with ``name``, ``size`` [width, height],
  ``matrix`` (3x3 K), ``distortions`` (k1 k2 p1 p2 [k3]), ``rotation`` (Rodrigues, world ->
  camera), ``translation`` (world -> camera, in the file's ``unit``: Pose2Sim writes metres,
  aniposelib the calibration board's unit), optional ``fisheye`` (only false is supported).
- *Qualisys* ``.qca.txt`` (XML): per ``<camera serial=..>`` a ``<transform>`` whose x, y, z
  are the camera centre in world mm and whose r11..r33, read row by row, are the rotation
  world -> Qualisys camera; the Qualisys camera looks along its -z with y up, so OpenCV's
  camera is that one turned by pi about x: ``R = diag(1, -1, -1) M``, ``t = -R C``.
  ``<intrinsic>`` focal lengths and centre points are in 1/64 pixel; the centre is measured
  from ``<fov_video>``'s left/top, which also gives the image size (right - left + 1, ...).
  Pose2Sim's converter divides the distortion coefficients by 64 as well; ``distortion=``
  says whether to do so (see :func:`read_qualisys`).
- *EasyMocap*: ``intri.yml`` (``names``, ``K_<name>``, ``dist_<name>``, optional ``H_``/``W_``)
  and ``extri.yml`` (``R_<name>`` Rodrigues 3x1, ``Rot_<name>`` 3x3, ``T_<name>`` 3x1 in
  metres), OpenCV FileStorage YAML.

:func:`fit_rig_to_videos` checks a rig's image sizes against the videos it is used with.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from ..errors import DataNotFoundError, InvalidInputError
from ..io.atomic import atomic_open
from ._filestorage import _open_storage, _storage_text, existing_file
from .cameras import Camera, Rig

__all__ = [
    "read_toml_rig",
    "write_toml_rig",
    "read_qualisys",
    "read_easymocap",
    "write_easymocap",
    "detect_rig_format",
    "fit_rig_to_videos",
]

UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
# top-level TOML tables that are not cameras (Pose2Sim skips the same ones)
_NOT_CAMERAS = ("metadata", "capture_volume", "charuco", "checkerboard")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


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


# -- TOML ------------------------------------------------------------------------------------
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


# -- Qualisys --------------------------------------------------------------------------------
def read_qualisys(path: str | os.PathLike, *, distortion: Literal["pose2sim", "file"] = "pose2sim") -> Rig:
    """Read the video cameras of a Qualisys ``.qca.txt`` calibration (see the module docstring).

    Cameras whose ``model`` is a marker camera are left out (video, hybrid, "none" or no model
    are kept, as Pose2Sim does), in natural order of their serials, each named by its serial.

    Args:
        distortion: ``"pose2sim"`` divides the file's distortion coefficients by 64, as
            Pose2Sim's converter does (so the rig equals Pose2Sim's TOML of the same file);
            ``"file"`` takes them as they are. Qualisys documents neither; check which
            reprojects your data better when distortion matters.
    """
    p = existing_file(path, "Qualisys calibration")
    if distortion not in ("pose2sim", "file"):
        raise InvalidInputError(f"distortion must be 'pose2sim' or 'file', got {distortion!r}")
    try:
        root = ET.parse(p).getroot()
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{p}: not a readable Qualisys XML file ({exc})") from exc
    tags = root.findall("cameras/camera")
    if root.tag != "calibration" or not tags:
        raise InvalidInputError(f"{p}: a Qualisys calibration has <calibration><cameras><camera ...>; found none")
    d_scale = 1 / 64 if distortion == "pose2sim" else 1.0
    cams = []
    for i, tag in enumerate(tags):
        serial = tag.get("serial", f"camera {i + 1}")
        model = tag.get("model")
        if model is not None and not any(m in model.lower() for m in ("video", "hybrid", "none")):
            continue  # a marker camera: no video to carve from

        def num(element: str, attr: str, serial=serial, tag=tag) -> float:
            e = tag.find(element)
            if e is None:
                raise InvalidInputError(f"{p}: camera {serial!r} has no <{element}>")
            v = e.get(attr)
            if v is None:
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> has no '{attr}'")
            try:
                x = float(v)
            except ValueError:
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> '{attr}' is not a number: {v!r}") from None
            if not math.isfinite(x):
                raise InvalidInputError(f"{p}: camera {serial!r} <{element}> '{attr}' is not finite: {v!r}")
            return x

        rot = tag.get("viewrotation", "0")
        if rot.strip() not in ("0", "0.0"):
            raise InvalidInputError(
                f"{p}: camera {serial!r} 'viewrotation' is {rot!r}; only 0 is supported (export the "
                "calibration with the view unrotated, or rotate the videos and calibration first)"
            )
        left, top = num("fov_video", "left"), num("fov_video", "top")
        size = (round(num("fov_video", "right") - left + 1), round(num("fov_video", "bottom") - top + 1))
        K = np.array(
            [
                [num("intrinsic", "focalLengthU") / 64, 0.0, num("intrinsic", "centerPointU") / 64 - left],
                [0.0, num("intrinsic", "focalLengthV") / 64, num("intrinsic", "centerPointV") / 64 - top],
                [0.0, 0.0, 1.0],
            ]
        )
        k = [num("intrinsic", a) for a in ("radialDistortion1", "radialDistortion2")]
        k += [num("intrinsic", a) for a in ("tangentalDistortion1", "tangentalDistortion2")]
        e = tag.find("intrinsic")
        if e is not None and e.get("radialDistortion3") is not None:
            k3 = num("intrinsic", "radialDistortion3")
            if k3 != 0:
                k.append(k3)
        M = np.array([[num("transform", f"r{r}{c}") for c in "123"] for r in "123"])
        if not np.allclose(M @ M.T, np.eye(3), atol=1e-6) or np.linalg.det(M) < 0:
            raise InvalidInputError(f"{p}: camera {serial!r} <transform> r11..r33 is not a rotation matrix")
        C = np.array([num("transform", a) for a in "xyz"])
        R = np.diag([1.0, -1.0, -1.0]) @ M
        try:
            cams.append((serial, Camera(K, np.array(k) * d_scale, R, -R @ C, size, name=serial)))
        except InvalidInputError as exc:
            raise InvalidInputError(f"{p}: camera {serial!r}: {exc}") from exc
    cams.sort(key=lambda sc: _natural_key(sc[0]))
    return _make_rig(p, [c for _, c in cams])


def _natural_key(s: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


# -- EasyMocap -------------------------------------------------------------------------------
def _easymocap_paths(intri_path, extri_path) -> tuple[Path, Path]:
    p = Path(intri_path)
    if extri_path is None:
        if not p.is_dir():
            if not p.exists():
                raise DataNotFoundError(f"EasyMocap calibration {p} does not exist")
            raise InvalidInputError(f"{p}: give the folder holding intri.yml and extri.yml, or both files")
        p, q = p / "intri.yml", p / "extri.yml"
    else:
        q = Path(extri_path)
    for f in (p, q):
        existing_file(f, "EasyMocap calibration file")
    return p, q


def read_easymocap(
    intri_path: str | os.PathLike, extri_path: str | os.PathLike | None = None, *, unit: str = "m"
) -> Rig:
    """Read EasyMocap's ``intri.yml`` + ``extri.yml`` (or a folder holding both).

    ``unit`` is the length unit of ``T_<name>`` (EasyMocap works in metres).
    """
    ip, ep = _easymocap_paths(intri_path, extri_path)
    mm = _unit_mm(unit, str(ep))
    _, fi = _open_storage(ip)
    _, fe = _open_storage(ep)
    try:
        names_node = fi.getNode("names")
        if names_node.empty() or not names_node.isSeq() or names_node.size() == 0:
            raise InvalidInputError(f"{ip}: no 'names' list of cameras")
        names = []
        for i in range(names_node.size()):
            n = names_node.at(i)
            names.append(n.string() if n.isString() else str(int(n.real())))

        def mat(fs, p, key, sizes):
            node = fs.getNode(key)
            if node.empty() or node.isNone():
                raise InvalidInputError(f"{p}: camera {key.split('_', 1)[1]!r} has no '{key}'")
            m = node.mat()
            if m is None:
                raise InvalidInputError(f"{p}: '{key}' is not a matrix")
            m = np.asarray(m, dtype=np.float64)
            if m.size not in sizes or not np.all(np.isfinite(m)):
                raise InvalidInputError(
                    f"{p}: '{key}' must hold {' or '.join(map(str, sizes))} finite numbers, has {m.size}"
                )
            return m

        def opt_int(key):
            node = fi.getNode(key)
            return None if node.empty() or node.isNone() else int(node.real())

        cams = []
        for name in names:
            K = mat(fi, ip, f"K_{name}", (9,)).reshape(3, 3)
            dist = mat(fi, ip, f"dist_{name}", (4, 5, 8, 12, 14)).reshape(-1)
            rot_node = fe.getNode(f"R_{name}")
            if rot_node.empty() or rot_node.isNone():
                R = mat(fe, ep, f"Rot_{name}", (9,)).reshape(3, 3)
            else:
                R = mat(fe, ep, f"R_{name}", (3, 9))
                R = cv2.Rodrigues(R.reshape(3))[0] if R.size == 3 else R.reshape(3, 3)
                rot_mat = fe.getNode(f"Rot_{name}")
                if not rot_mat.empty() and not np.allclose(
                    mat(fe, ep, f"Rot_{name}", (9,)).reshape(3, 3), R, atol=1e-6
                ):
                    raise InvalidInputError(f"{ep}: 'R_{name}' and 'Rot_{name}' are different rotations")
            T = mat(fe, ep, f"T_{name}", (3,)).reshape(3) * mm
            w, h = opt_int(f"W_{name}"), opt_int(f"H_{name}")
            try:
                cams.append(Camera(K, dist, R, T, None if w is None or h is None else (w, h), name=name))
            except InvalidInputError as exc:
                raise InvalidInputError(f"{ip}: camera {name!r}: {exc}") from exc
    finally:
        fi.release()
        fe.release()
    return _make_rig(ip, cams)


def write_easymocap(path: str | os.PathLike, rig: Rig, *, unit: str = "m") -> tuple[Path, Path]:
    """Write ``intri.yml`` and ``extri.yml`` into the folder ``path`` (translations in ``unit``).

    Image sizes go in as ``W_<name>``/``H_<name>`` (EasyMocap ignores them). Returns both paths.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: give an existing folder for intri.yml and extri.yml")
    mm = _unit_mm(unit, str(folder))
    for c in rig:
        if not _BARE_KEY.fullmatch(c.name):
            raise InvalidInputError(
                f"camera name {c.name!r} cannot be an EasyMocap key (letters, digits, _ and - only); rename it"
            )

    def intri(fs):
        fs.write("names", rig.names)
        for c in rig:
            fs.write(f"K_{c.name}", c.K)
            d = c.dist if c.dist.size >= 5 else np.r_[c.dist, np.zeros(5 - c.dist.size)]
            fs.write(f"dist_{c.name}", d.reshape(1, -1))
            if c.image_size is not None:
                fs.write(f"W_{c.name}", int(c.image_size[0]))
                fs.write(f"H_{c.name}", int(c.image_size[1]))

    def extri(fs):
        fs.write("names", rig.names)
        for c in rig:
            fs.write(f"R_{c.name}", c.rvec.reshape(3, 1))
            fs.write(f"Rot_{c.name}", c.R)
            fs.write(f"T_{c.name}", (c.tvec / mm).reshape(3, 1))

    out = []
    for name, write in (("intri.yml", intri), ("extri.yml", extri)):
        with atomic_open(folder / name, "w", encoding="utf-8") as f:
            f.write(_storage_text(".yml", write))
        out.append(folder / name)
    return out[0], out[1]


# -- dispatch and video sizes ----------------------------------------------------------------
def detect_rig_format(path: str | os.PathLike) -> str:
    """Which rig format ``path`` holds: ``"toml"``, ``"qualisys"``, ``"easymocap"`` (a folder
    with intri.yml and extri.yml, or one of them), ``"opencv"`` (a FileStorage rig file) or
    ``"opencv_folder"`` (sub-folders each with a config.xml/.yml)."""
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"rig {p} does not exist")
    if p.is_dir():
        if (p / "intri.yml").is_file() and (p / "extri.yml").is_file():
            return "easymocap"
        if any(q.suffix.lower() in (".xml", ".yml", ".yaml", ".json") for q in p.glob("*/config.*")):
            return "opencv_folder"
        raise InvalidInputError(
            f"{p}: a rig folder holds intri.yml + extri.yml (EasyMocap) or sub-folders with a config.xml each"
        )
    name = p.name.lower()
    if name.endswith(".toml"):
        return "toml"
    if name.endswith(".qca.txt") or name.endswith(".qca"):
        return "qualisys"
    if name in ("intri.yml", "extri.yml") and (p.parent / "intri.yml").is_file() and (p.parent / "extri.yml").is_file():
        return "easymocap"
    if p.suffix.lower() in (".xml", ".txt"):
        with open(p, "rb") as f:
            head = f.read(4096).decode("utf-8", errors="replace")
        if "<calibration" in head:
            return "qualisys"
        if p.suffix.lower() == ".xml":
            return "opencv"
    if p.suffix.lower() in (".yml", ".yaml", ".json"):
        return "opencv"
    raise InvalidInputError(
        f"{p}: unknown rig format; nssjax reads .toml (Pose2Sim/Anipose/FreeMoCap), .qca.txt (Qualisys), "
        "EasyMocap folders (intri.yml + extri.yml) and OpenCV FileStorage .xml/.yml/.json rig files"
    )


def _scaled(cam: Camera, s: float) -> Camera:
    K = cam.K.copy()
    K[0, 0] *= s
    K[1, 1] *= s
    K[0, 1] *= s
    K[:2, 2] = (K[:2, 2] + 0.5) * s - 0.5
    size = None if cam.image_size is None else (round(cam.image_size[0] * s), round(cam.image_size[1] * s))
    return Camera(K, cam.dist, cam.rvec, cam.tvec, size, cam.name)


def fit_rig_to_videos(
    rig: Rig, sizes: Sequence[tuple[int, int]], *, scale: float | None = None
) -> tuple[Rig, list[str]]:
    """Give each camera its video's ``(width, height)``, checking it against the calibration.

    A size within 1% of the calibrated one in each dimension, with the same aspect ratio to 1%
    (a few rows cropped or padded by the encoder: pose2sim_balancing's 1080 x 1920 videos
    against a calibrated 1088 x 1920) keeps K as it is and adds a warning; anything else
    raises. ``scale`` (e.g. 0.5 for videos downscaled after calibration) scales K first
    (``f s``; ``(c + 0.5) s - 0.5``) and the calibrated size with it. Cameras without a
    calibrated size take the video's. Returns ``(rig, warnings)``.
    """
    if len(sizes) != len(rig):
        raise InvalidInputError(f"{len(sizes)} video sizes for {len(rig)} cameras ({', '.join(rig.names)})")
    if scale is not None and (
        isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(scale) or scale <= 0
    ):
        raise InvalidInputError(f"scale must be a positive number (0.5 for half-size videos), got {scale!r}")
    cams, warnings = [], []
    for cam, size in zip(rig, sizes, strict=True):
        w, h = (int(v) for v in size)
        if w < 1 or h < 1:
            raise InvalidInputError(f"camera {cam.name!r}: video size must be (width, height) > 0, got {size}")
        if scale is not None and scale != 1:
            cam = _scaled(cam, float(scale))
        if cam.image_size is not None and cam.image_size != (w, h):
            W, H = cam.image_size
            near = abs(w - W) <= 0.01 * W and abs(h - H) <= 0.01 * H
            if not (near and abs((w / h) / (W / H) - 1) <= 0.01):
                hint = ""
                if abs((w / h) / (W / H) - 1) <= 0.01:
                    hint = f" (the video looks scaled by {w / W:.4g}: pass scale={w / W:.4g} if so)"
                elif abs((w / h) / (H / W) - 1) <= 0.01:
                    hint = " (width and height look swapped: a rotated video needs a rotated calibration)"
                raise InvalidInputError(
                    f"camera {cam.name!r}: its video is {w}x{h} but it was calibrated at {W}x{H}"
                    f"{' after scale=' + format(scale, 'g') if scale not in (None, 1) else ''}{hint}; "
                    "pass scale= for videos resized after calibration, otherwise recalibrate at the video's size"
                )
            warnings.append(
                f"camera {cam.name!r}: video {w}x{h}, calibrated {W}x{H}; K kept as it is "
                "(a few border pixels cropped or padded)"
            )
        cams.append(cam.with_image_size((w, h)))
    return Rig(tuple(cams)), warnings
