"""Volume files: one frame as ``.npz``/``.npy``, a sequence as one ``.npz``.

``.npz`` keys: ``occupancy`` (bool, ``(X, Y, Z)`` or ``(T, X, Y, Z)``), ``voxel_size`` (3,) mm,
``origin`` (3,) mm, or ``(T, 3)`` for a sequence whose grid moves, and optional ``fps``.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DataNotFoundError, InvalidInputError
from ..types import Volume
from .atomic import atomic_path

__all__ = ["save_volume", "load_volume", "save_sequence", "load_sequence"]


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
            return p, {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise InvalidInputError(f"{p}: not a readable NumPy file ({exc})") from exc


def _occupancy(p: Path, data: dict[str, np.ndarray]) -> np.ndarray:
    if "occupancy" not in data:
        raise InvalidInputError(
            f"{p}: no 'occupancy' array (found {sorted(data)}); save volumes with nssjax"
        )
    occ = data["occupancy"]
    if occ.dtype != np.bool_:
        if np.issubdtype(occ.dtype, np.integer) and np.isin(occ, (0, 1)).all():
            occ = occ.astype(bool)
        else:
            raise InvalidInputError(
                f"{p}: occupancy has dtype {occ.dtype}; expected bool (or 0/1 integers)"
            )
    return occ


def _grid(p: Path, data, voxel_size, origin):
    vs = data.get("voxel_size", voxel_size) if voxel_size is None else voxel_size
    if vs is None:
        raise InvalidInputError(
            f"{p}: the file stores no voxel size; pass voxel_size= (mm) when loading"
        )
    org = data.get("origin", np.zeros(3)) if origin is None else origin
    return vs, org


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
                np.savez_compressed(
                    f, occupancy=volume.occupancy, voxel_size=volume.voxel_size, origin=volume.origin
                )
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


def save_sequence(path: str | os.PathLike, volumes: Sequence[Volume], *, fps: float | None = None) -> Path:
    """Write frames of one grid shape and voxel size as ``(T, X, Y, Z)`` in one ``.npz``."""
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
    with atomic_path(p) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f, occupancy=np.stack([v.occupancy for v in vols]), voxel_size=vs, origin=origin, **extra
            )
    return p


def sequence_fps(path: str | os.PathLike) -> float | None:
    """The capture rate stored in a sequence file by ``save_sequence(..., fps=)``, or None."""
    _, data = _read(path)
    if "fps" not in data:
        return None
    fps = float(np.asarray(data["fps"]))
    return fps if np.isfinite(fps) and fps > 0 else None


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
    if org.ndim == 1:
        org = np.broadcast_to(org, (occ.shape[0], 3))
    if org.shape != (occ.shape[0], 3):
        raise InvalidInputError(f"{p}: origin has shape {org.shape}, expected (3,) or (T, 3)")
    return [Volume(occ[t], vs, org[t]) for t in range(occ.shape[0])]
