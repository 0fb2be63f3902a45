"""Camera files: OpenCV FileStorage (XML / YAML / JSON), projection matrices, rig files.

- A *camera file* is an OpenCV FileStorage map with ``CameraMatrix`` (3x3),
  ``DistortionCoeffs``, and for a posed camera ``Rotation`` (a Rodrigues 3x1 vector or a
  3x3 matrix) and ``Translation`` (3x1, mm) -- the layout of uu_4cam's ``config.xml``;
  an *intrinsics file* has the first two only. Common alternative key names
  (``camera_matrix``, ``distortion_coefficients``, ``rvec``, ``tvec``, ...) are accepted and
  an optional ``image_width``/``image_height`` (or ``ImageSize``) is read.
- XML files that lack the ``<?xml version="1.0"?>`` header (uu_4cam's ``intrinsics.xml``)
  are read by adding the header in memory; anything else FileStorage cannot parse raises
  :class:`InvalidInputError` naming the file.
- *Projection matrices*: ``.mat`` (a cell or a (N, 3, 4) / (3, 4, N) array, key ``P`` by
  default), ``.npy`` (N, 3, 4), or ``.npz`` with one such array.
- A *rig file* is a FileStorage file with ``cameras``: a sequence of maps ``name``,
  ``image_size`` [w, h], ``K``, ``dist``, ``rvec``, ``tvec``. :func:`read_rig` also accepts
  a folder whose sub-folders each hold a camera file (``config.xml``), sorted by name.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataNotFoundError, InvalidInputError
from ..io.atomic import atomic_open
from ._filestorage import _FS_SUFFIXES, _open_storage, _storage_text
from .cameras import Camera, Rig

__all__ = [
    "read_camera",
    "read_intrinsics",
    "write_camera",
    "read_projection_matrices",
    "read_rig",
    "write_rig",
    "read_board_file",
]

_K_KEYS = ("CameraMatrix", "camera_matrix", "cameraMatrix", "K", "intrinsic_matrix")
_D_KEYS = ("DistortionCoeffs", "distortion_coefficients", "distCoeffs", "dist", "D")
_R_KEYS = ("Rotation", "rotation", "rvec", "R", "rotation_vector")
_T_KEYS = ("Translation", "translation", "tvec", "T", "translation_vector")


def _node(fs: cv2.FileStorage, keys) -> cv2.FileNode | None:
    for k in keys:
        n = fs.getNode(k)
        if not n.empty() and not n.isNone():
            return n
    return None


def _matrix(p: Path, node: cv2.FileNode, what: str) -> np.ndarray:
    if node.isSeq():
        vals = [node.at(i).real() for i in range(node.size())]
        return np.asarray(vals, dtype=np.float64)
    m = node.mat()
    if m is None:
        raise InvalidInputError(f"{p}: {what} is not a matrix")
    return np.asarray(m, dtype=np.float64)


def _image_size(fs: cv2.FileStorage) -> tuple[int, int] | None:
    w, h = fs.getNode("image_width"), fs.getNode("image_height")
    if not w.empty() and not h.empty():
        return int(w.real()), int(h.real())
    n = _node(fs, ("ImageSize", "image_size", "imageSize"))
    if n is not None:
        vals = n.mat() if not n.isSeq() else [n.at(i).real() for i in range(n.size())]
        vals = np.asarray(vals).reshape(-1)
        if vals.size == 2:
            return int(vals[0]), int(vals[1])
    return None


def read_intrinsics(
    path: str | os.PathLike,
) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
    """``(K, dist, image_size or None)`` from a camera or intrinsics file."""
    p, fs = _open_storage(path)
    try:
        kn = _node(fs, _K_KEYS)
        if kn is None:
            raise InvalidInputError(f"{p}: no camera matrix (looked for {', '.join(_K_KEYS)})")
        K = _matrix(p, kn, "CameraMatrix").reshape(-1)
        if K.size != 9:
            raise InvalidInputError(f"{p}: CameraMatrix must have 9 entries, has {K.size}")
        dn = _node(fs, _D_KEYS)
        dist = np.zeros(0) if dn is None else _matrix(p, dn, "DistortionCoeffs").reshape(-1)
        return K.reshape(3, 3), dist, _image_size(fs)
    finally:
        fs.release()


def read_camera(
    path: str | os.PathLike,
    *,
    image_size: tuple[int, int] | None = None,
    name: str | None = None,
    require_pose: bool = True,
) -> Camera:
    """Read one camera from an OpenCV FileStorage file.

    Args:
        image_size: ``(width, height)`` when the file does not store it.
        name: camera name; default the file's folder name (``cam1/config.xml`` -> ``cam1``).
        require_pose: raise when the file has no Rotation/Translation; with False an
            intrinsics-only file gives a camera at the world origin.
    """
    K, dist, size = read_intrinsics(path)
    p, fs = _open_storage(path)
    try:
        rn, tn = _node(fs, _R_KEYS), _node(fs, _T_KEYS)
        if rn is None or tn is None:
            if require_pose:
                raise InvalidInputError(
                    f"{p}: no Rotation/Translation (an intrinsics-only file?); read it with "
                    "read_intrinsics, or pass require_pose=False for a camera at the origin"
                )
            rvec, tvec = np.zeros(3), np.zeros(3)
        else:
            rvec = _matrix(p, rn, "Rotation")
            tvec = _matrix(p, tn, "Translation").reshape(-1)
            rvec = rvec.reshape(3, 3) if rvec.size == 9 else rvec.reshape(-1)
    finally:
        fs.release()
    if name is None:
        name = p.parent.name if p.stem in ("config", "intrinsics", "camera", "calibration") else p.stem
    try:
        return Camera(K, dist, rvec, tvec, image_size if image_size is not None else size, name=name)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{p}: {exc}") from exc


def _check_suffix(p: Path) -> str:
    s = p.suffix.lower()
    if s not in _FS_SUFFIXES:
        raise InvalidInputError(f"{p}: write camera files as {', '.join(_FS_SUFFIXES)}")
    return s


def write_camera(path: str | os.PathLike, camera: Camera) -> Path:
    """Write one camera as an OpenCV FileStorage file (the config.xml layout), atomically."""
    p = Path(path)
    s = _check_suffix(p)

    def write(fs):
        fs.write("CameraMatrix", camera.K)
        fs.write("DistortionCoeffs", camera.dist.reshape(1, -1) if camera.dist.size else np.zeros((1, 5)))
        fs.write("Rotation", camera.rvec.reshape(3, 1))
        fs.write("Translation", camera.tvec.reshape(3, 1))
        if camera.image_size is not None:
            fs.write("image_width", int(camera.image_size[0]))
            fs.write("image_height", int(camera.image_size[1]))

    text = _storage_text(s, write)
    with atomic_open(p, "w", encoding="utf-8") as f:
        f.write(text)
    return p


def write_rig(path: str | os.PathLike, rig: Rig) -> Path:
    """Write every camera of a rig into one FileStorage file, atomically."""
    p = Path(path)
    s = _check_suffix(p)

    def write(fs):
        fs.startWriteStruct("cameras", cv2.FileNode_SEQ)
        for cam in rig:
            fs.startWriteStruct("", cv2.FileNode_MAP)
            fs.write("name", cam.name)
            if cam.image_size is not None:
                fs.write("image_size", np.asarray(cam.image_size, dtype=np.float64).reshape(1, 2))
            fs.write("K", cam.K)
            fs.write("dist", cam.dist.reshape(1, -1) if cam.dist.size else np.zeros((1, 5)))
            fs.write("rvec", cam.rvec.reshape(3, 1))
            fs.write("tvec", cam.tvec.reshape(3, 1))
            fs.endWriteStruct()
        fs.endWriteStruct()

    text = _storage_text(s, write)
    with atomic_open(p, "w", encoding="utf-8") as f:
        f.write(text)
    return p


def read_rig(path: str | os.PathLike, *, image_sizes=None, unit: str | None = None) -> Rig:
    """Read a rig file (see the module docstring) or a folder of per-camera folders.

    Also reads the formats of :mod:`nssjax.capture.rigfiles` (chosen by
    :func:`~nssjax.capture.rigfiles.detect_rig_format`): Pose2Sim / Anipose / FreeMoCap
    ``.toml``, Qualisys ``.qca.txt`` and EasyMocap folders (intri.yml + extri.yml).
    ``unit`` is the length unit of a TOML or EasyMocap file (default metres); the other
    formats are in mm.
    """
    from .rig_easymocap import read_easymocap
    from .rig_qualisys import read_qualisys
    from .rig_toml import read_toml_rig
    from .rigfiles import detect_rig_format

    p = Path(path)
    fmt = detect_rig_format(p)
    if unit is not None and fmt not in ("toml", "easymocap"):
        raise InvalidInputError(f"{p}: unit= applies to TOML and EasyMocap rigs; this {fmt} rig is in mm")
    if fmt in ("toml", "qualisys", "easymocap"):
        if fmt == "toml":
            rig = read_toml_rig(p, unit=unit or "m")
        elif fmt == "qualisys":
            rig = read_qualisys(p)
        else:
            rig = read_easymocap(p if p.is_dir() else p.parent, unit=unit or "m")
        return rig if image_sizes is None else rig.with_image_sizes(image_sizes)
    if p.is_dir():
        files = sorted(q for q in p.glob("*/config.*") if q.suffix.lower() in _FS_SUFFIXES)
        if not files:
            raise InvalidInputError(f"{p}: a rig folder needs sub-folders with a config.xml/.yml camera file each")
        cams = [read_camera(f) for f in files]
    else:
        p, fs = _open_storage(p)
        try:
            seq = fs.getNode("cameras")
            if seq.empty() or not seq.isSeq():
                raise InvalidInputError(f"{p}: a rig file needs a 'cameras' sequence; for one camera use read_camera")
            cams = []
            for i in range(seq.size()):
                n = seq.at(i)

                def get(key, n=n, i=i):
                    v = n.getNode(key)
                    if v.empty():
                        raise InvalidInputError(f"{p}: camera {i} has no '{key}'")
                    return np.asarray(v.mat(), dtype=np.float64)

                nm = n.getNode("name")
                size_node = n.getNode("image_size")
                size = None
                if not size_node.empty():
                    sz = np.asarray(size_node.mat()).reshape(-1)
                    size = (int(sz[0]), int(sz[1]))
                rv = get("rvec")
                cams.append(
                    Camera(
                        get("K"),
                        get("dist").reshape(-1),
                        rv.reshape(3, 3) if rv.size == 9 else rv.reshape(-1),
                        get("tvec").reshape(-1),
                        size,
                        name="" if nm.empty() else nm.string(),
                    )
                )
        finally:
            fs.release()
    rig = Rig(tuple(cams))
    if image_sizes is not None:
        rig = rig.with_image_sizes(image_sizes)
    return rig


def read_projection_matrices(path: str | os.PathLike, *, key: str | None = None) -> list[np.ndarray]:
    """3x4 projection matrices from ``.mat`` (key ``P`` by default), ``.npy`` or ``.npz``."""
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"projection matrix file {p} does not exist")
    suffix = p.suffix.lower()
    if suffix == ".mat":
        import scipy.io

        try:
            data = scipy.io.loadmat(p)
        except (ValueError, OSError, NotImplementedError) as exc:
            raise InvalidInputError(f"{p}: scipy cannot read this .mat file ({exc})") from exc
        names = [k for k in data if not k.startswith("__")]
        k = key or ("P" if "P" in names else (names[0] if len(names) == 1 else None))
        if k is None or k not in data:
            raise InvalidInputError(f"{p}: say which variable holds the matrices (key=), found {names}")
        arr = data[k]
        if arr.dtype == object:
            mats = [np.asarray(m, dtype=np.float64) for m in arr.reshape(-1)]
        else:
            arr = np.asarray(arr, dtype=np.float64)
            if arr.ndim == 3 and arr.shape[:2] == (3, 4):
                arr = np.moveaxis(arr, -1, 0)
            mats = list(arr.reshape(-1, 3, 4)) if arr.size % 12 == 0 else [arr]
    elif suffix in (".npy", ".npz"):
        try:
            if suffix == ".npy":
                arr = np.load(p, allow_pickle=False)
            else:
                with np.load(p, allow_pickle=False) as z:
                    k = key or (z.files[0] if len(z.files) == 1 else "P")
                    if k not in z.files:
                        raise InvalidInputError(f"{p}: no array {k!r} (found {z.files}); pass key=")
                    arr = z[k]
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"{p}: not a readable NumPy file ({exc})") from exc
        arr = np.asarray(arr, dtype=np.float64)
        mats = list(arr.reshape(-1, 3, 4)) if arr.ndim >= 2 and arr.shape[-2:] == (3, 4) else [arr]
    else:
        raise InvalidInputError(f"{p}: projection matrices come as .mat, .npy or .npz")
    for i, m in enumerate(mats):
        if m.shape != (3, 4):
            raise InvalidInputError(f"{p}: matrix {i} has shape {m.shape}, expected (3, 4)")
    return mats


def read_board_file(path: str | os.PathLike) -> tuple[int, int, float]:
    """``(columns, rows, square_mm)`` of inner corners from a checkerboard.xml-style file
    (``CheckerBoardWidth``, ``CheckerBoardHeight``, ``CheckerBoardSquareSize``)."""
    p, fs = _open_storage(path)
    try:
        vals = []
        for k in ("CheckerBoardWidth", "CheckerBoardHeight", "CheckerBoardSquareSize"):
            n = fs.getNode(k)
            if n.empty():
                raise InvalidInputError(f"{p}: no {k}")
            vals.append(n.real())
    finally:
        fs.release()
    return int(vals[0]), int(vals[1]), float(vals[2])
