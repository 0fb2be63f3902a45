"""Volume files: one frame as ``.npz``/``.npy``, a sequence as one ``.npz``.

``.npz`` keys: ``occupancy`` (bool, ``(X, Y, Z)`` or ``(T, X, Y, Z)``), ``voxel_size`` (3,) mm,
``origin`` (3,) mm, or ``(T, 3)`` for a sequence whose grid moves, and optional ``fps``.

A sequence carved from videos may also store its *capture record* (:class:`CaptureRecord`,
written by ``nssjax capture``): the rig as plain arrays, per camera C in the rig's order,
``rig_names`` (C,) str, ``rig_image_size`` (C, 2) ``(width, height)`` (0 where unknown),
``rig_K`` (C, 3, 3), ``rig_dist`` (C, D) zero-padded with ``rig_dist_n`` (C,) the true lengths,
``rig_rvec`` (C, 3), ``rig_tvec`` (C, 3) mm; ``capture_videos`` (C,) absolute paths (a video
file or an image folder), ``capture_frame_indices`` (T,) the video frame of every stored
volume, and optionally ``capture_masks`` (C,) absolute mask folders.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DataNotFoundError, InvalidInputError
from ..types import Volume
from .atomic import atomic_path

if TYPE_CHECKING:
    from ..capture.cameras import Rig

__all__ = ["CaptureRecord", "save_volume", "load_volume", "save_sequence", "load_sequence", "load_capture"]


@dataclass(frozen=True, eq=False)
class CaptureRecord:
    """Where a carved sequence came from: the rig (with the videos' image sizes), one video file
    or image folder per camera (absolute paths), the video frame of every volume, the mask
    folders when the silhouettes were read from masks (else None)."""

    rig: Rig
    videos: tuple[str, ...]
    frame_indices: np.ndarray
    masks: tuple[str, ...] | None = None

    def __post_init__(self):
        n = len(self.rig)
        videos = tuple(str(v) for v in self.videos)
        if len(videos) != n:
            raise InvalidInputError(f"a capture record of {n} cameras needs {n} videos, got {len(videos)}")
        idx = np.array(self.frame_indices, dtype=np.int64).reshape(-1)
        if idx.size and idx.min() < 0:
            raise InvalidInputError("capture frame indices must be >= 0")
        idx.flags.writeable = False
        masks = None if self.masks is None else tuple(str(m) for m in self.masks)
        if masks is not None and len(masks) != n:
            raise InvalidInputError(f"a capture record of {n} cameras needs {n} mask folders, got {len(masks)}")
        object.__setattr__(self, "videos", videos)
        object.__setattr__(self, "frame_indices", idx)
        object.__setattr__(self, "masks", masks)

    def arrays(self) -> dict[str, np.ndarray]:
        """The record as the plain arrays a sequence file stores (see the module docstring)."""
        cams = list(self.rig)
        dmax = max((c.dist.size for c in cams), default=0)
        dist = np.zeros((len(cams), dmax))
        for i, c in enumerate(cams):
            dist[i, : c.dist.size] = c.dist
        out = {
            "rig_names": np.array([c.name for c in cams], dtype=str),
            "rig_image_size": np.array([c.image_size or (0, 0) for c in cams], dtype=np.int64),
            "rig_K": np.stack([c.K for c in cams]),
            "rig_dist": dist,
            "rig_dist_n": np.array([c.dist.size for c in cams], dtype=np.int64),
            "rig_rvec": np.stack([c.rvec for c in cams]),
            "rig_tvec": np.stack([c.tvec for c in cams]),
            "capture_videos": np.array(self.videos, dtype=str),
            "capture_frame_indices": self.frame_indices,
        }
        if self.masks is not None:
            out["capture_masks"] = np.array(self.masks, dtype=str)
        return out

    @classmethod
    def from_arrays(cls, data: dict[str, np.ndarray], *, where: str = "") -> CaptureRecord | None:
        """The record stored in a sequence file's arrays, or None when it stores none."""
        from ..capture.cameras import Camera, Rig

        if "rig_K" not in data:
            return None
        need = ("rig_names", "rig_image_size", "rig_dist", "rig_dist_n", "rig_rvec", "rig_tvec",
                "capture_videos", "capture_frame_indices")  # fmt: skip
        missing = [k for k in need if k not in data]
        if missing:
            raise InvalidInputError(f"{where}: incomplete capture record, missing {missing}")
        cams = []
        try:
            for i, name in enumerate(data["rig_names"].tolist()):
                w, h = (int(v) for v in data["rig_image_size"][i])
                n = int(data["rig_dist_n"][i])
                size = (w, h) if w > 0 and h > 0 else None
                K, dist, rvec, tvec = (data[k][i] for k in ("rig_K", "rig_dist", "rig_rvec", "rig_tvec"))
                cams.append(Camera(K, dist[:n], rvec, tvec, size, name=str(name)))
            masks = data.get("capture_masks")
            return cls(
                Rig(tuple(cams)),
                tuple(data["capture_videos"].tolist()),
                data["capture_frame_indices"],
                None if masks is None else tuple(masks.tolist()),
            )
        except (IndexError, ValueError) as exc:
            raise InvalidInputError(f"{where}: unreadable capture record ({exc})") from exc


def _read(path: str | os.PathLike) -> tuple[Path, dict[str, np.ndarray]]:
    p = Path(path)
    if not p.exists():
        raise DataNotFoundError(f"volume file {p} does not exist")
    if p.suffix not in (".npz", ".npy"):
        raise InvalidInputError(f"{p}: expected a .npz or .npy volume file, got '{p.suffix}'")
    try:
        if p.suffix == ".npy":
            return p, {"occupancy": np.load(p, allow_pickle=False)}
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError) as exc:
        # an empty file (an interrupted copy), a corrupt deflate stream, a damaged header, a damaged
        # compression-method field (zipfile: "That compression method is not supported")
        raise InvalidInputError(f"{p}: not a readable NumPy file ({type(exc).__name__}: {exc}); copy it again") from exc
    except MemoryError as exc:  # a header that declares an impossible shape
        raise InvalidInputError(f"{p}: its header declares an array too large to load; the file is damaged") from exc
    odd = sorted(k for k, v in data.items() if not isinstance(v, np.ndarray))  # a member not named .npy: raw bytes
    if odd:
        raise InvalidInputError(f"{p}: member(s) {odd} are not NumPy arrays (a damaged file, or not one nssjax wrote); "
                                "copy it again, or save the volumes with nssjax")  # fmt: skip
    return p, data


def _occupancy(p: Path, data: dict[str, np.ndarray]) -> np.ndarray:
    if "occupancy" not in data:
        raise InvalidInputError(f"{p}: no 'occupancy' array (found {sorted(data)}); save volumes with nssjax")
    occ = data["occupancy"]
    if occ.dtype != np.bool_:
        if np.issubdtype(occ.dtype, np.integer) and np.isin(occ, (0, 1)).all():
            occ = occ.astype(bool)
        else:
            raise InvalidInputError(f"{p}: occupancy has dtype {occ.dtype}; expected bool (or 0/1 integers)")
    return occ


def _numbers(p: Path, value, what: str) -> np.ndarray:
    """A stored (or given) grid value as float64, or nssjax's error naming the file."""
    arr = np.asarray(value)
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InvalidInputError(f"{p}: the {what} is not numbers (dtype {arr.dtype}, shape {arr.shape}); save volumes "
                                "with nssjax, or pass it when loading")  # fmt: skip
    return arr.astype(np.float64)


def _grid(p: Path, data, voxel_size, origin):
    vs = data.get("voxel_size", voxel_size) if voxel_size is None else voxel_size
    if vs is None:
        raise InvalidInputError(f"{p}: the file stores no voxel size; pass voxel_size= (mm) when loading")
    org = data.get("origin", np.zeros(3)) if origin is None else origin
    return _numbers(p, vs, "voxel size"), _numbers(p, org, "origin")


def save_volume(path: str | os.PathLike, volume: Volume) -> Path:
    """Write one volume atomically (``.npz``: with its grid; ``.npy``: occupancy only)."""
    p = Path(path)
    if p.suffix not in (".npz", ".npy"):
        raise InvalidInputError(f"{p}: volume files end in .npz or .npy")
    with atomic_path(p) as tmp:
        with open(tmp, "wb") as f:
            if p.suffix == ".npy":
                np.save(f, volume.occupancy)
            else:
                np.savez_compressed(f, occupancy=volume.occupancy, voxel_size=volume.voxel_size, origin=volume.origin)
    return p


def load_volume(path: str | os.PathLike, *, voxel_size=None, origin=None) -> Volume:
    """Read one volume; a 4-D file is refused with a pointer to :func:`load_sequence`."""
    p, data = _read(path)
    occ = _occupancy(p, data)
    if occ.ndim == 4:
        raise InvalidInputError(f"{p} holds a sequence of {occ.shape[0]} frames; use load_sequence")
    vs, org = _grid(p, data, voxel_size, origin)
    if np.ndim(org) == 2:
        raise InvalidInputError(f"{p}: per-frame origins belong to a sequence; use load_sequence")
    return Volume(occ, vs, org)


def save_sequence(
    path: str | os.PathLike,
    volumes: Sequence[Volume],
    *,
    fps: float | None = None,
    capture: CaptureRecord | None = None,
) -> Path:
    """Write frames of one grid shape and voxel size as ``(T, X, Y, Z)`` in one ``.npz``,
    with the capture record when given (its ``frame_indices`` one per volume)."""
    p = Path(path)
    if p.suffix != ".npz":
        raise InvalidInputError(f"{p}: a volume sequence is stored as .npz")
    vols = list(volumes)
    if not vols:
        raise InvalidInputError("save_sequence needs at least one volume")
    shape, vs = vols[0].shape, vols[0].voxel_size
    for t, v in enumerate(vols):
        if v.shape != shape or not np.allclose(v.voxel_size, vs):
            raise InvalidInputError(
                f"frame {t} has grid {v.shape} at {v.voxel_size.tolist()} mm, frame 0 has {shape} "
                f"at {vs.tolist()} mm; pad or re-voxelize the frames to one grid first"
            )
    origins = np.stack([v.origin for v in vols])
    origin = origins[0] if np.allclose(origins, origins[0]) else origins
    extra = {} if fps is None else {"fps": np.float64(fps)}
    if capture is not None:
        if len(capture.frame_indices) != len(vols):
            raise InvalidInputError(
                f"the capture record has {len(capture.frame_indices)} frame indices for {len(vols)} volumes"
            )
        extra.update(capture.arrays())
    with atomic_path(p) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f, occupancy=np.stack([v.occupancy for v in vols]), voxel_size=vs, origin=origin, **extra
            )
    return p


FPS_RANGE = (0.01, 100_000.0)
"""Capture rates a sequence file may store (Hz): a frame every 100 s to 100 kHz."""


def sequence_fps(path: str | os.PathLike) -> float | None:
    """The capture rate stored in a sequence file by ``save_sequence(..., fps=)``, or None."""
    _, data = _read(path)
    if "fps" not in data:
        return None
    raw = np.asarray(data["fps"])
    if raw.shape != () or not np.issubdtype(raw.dtype, np.number) or np.issubdtype(raw.dtype, np.complexfloating):
        raise InvalidInputError(
            f"{path}: the stored fps is not one number (shape {raw.shape}, dtype {raw.dtype}); "
            "pass --fps / fps= instead"
        )
    fps = float(raw)
    if not (np.isfinite(fps) and FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
        raise InvalidInputError(
            f"{path}: the stored fps {fps!r} is not a capture rate ({FPS_RANGE[0]:g} to {FPS_RANGE[1]:g} Hz); "
            "pass --fps / fps= instead"
        )
    return fps


def load_sequence(path: str | os.PathLike, *, voxel_size=None, origin=None) -> list[Volume]:
    """Read a sequence file (a single-frame file gives a list of one)."""
    p, data = _read(path)
    occ = _occupancy(p, data)
    if occ.ndim == 3:
        occ = occ[None]
    if occ.ndim != 4:
        raise InvalidInputError(f"{p}: occupancy must be (T, X, Y, Z), got shape {occ.shape}")
    vs, org = _grid(p, data, voxel_size, origin)
    org = np.asarray(org, dtype=np.float64)
    if org.ndim <= 1 and org.size in (1, 3):  # one origin (or one number) for every frame
        org = np.broadcast_to(org, (occ.shape[0], 3))
    if org.shape != (occ.shape[0], 3):
        raise InvalidInputError(f"{p}: origin has shape {org.shape}, expected (3,) or (T, 3)")
    return [Volume(occ[t], vs, org[t]) for t in range(occ.shape[0])]


def load_capture(path: str | os.PathLike) -> CaptureRecord | None:
    """The capture record of a sequence file (``save_sequence(..., capture=)``), or None."""
    p, data = _read(path)
    rec = CaptureRecord.from_arrays(data, where=str(p))
    if rec is not None and "occupancy" in data:
        t = data["occupancy"].shape[0] if data["occupancy"].ndim == 4 else 1
        if len(rec.frame_indices) != t:
            raise InvalidInputError(
                f"{p}: the capture record has {len(rec.frame_indices)} frame indices for {t} volumes"
            )
    return rec
