"""PLY files (Stanford polygon format, binary little-endian): joints and bones, skeleton curves, volumes.

Every writer puts positions in ``double`` vertex properties ``x, y, z`` (the file's ``units``, mm by
default, and axes: ``up="y"`` converts as Pose2Sim and the TRC files do, file ``(X, Y, Z)`` = world
``(Y, Z, X)``), line segments in an ``edge`` element (``vertex1, vertex2``, the usual PLY edge
element MeshLab and CloudCompare read) and triangles in a ``face`` element (``vertex_indices``).

- :func:`write_joints_ply`: a motion's joints and the bones between them, one frame or all of
  them in one file (vertex properties ``frame`` and ``joint``, the index into
  ``kinematics.model.JOINT_NAMES``, listed in the header's comments);
- :func:`write_curve_ply`: a frame's skeleton curve (``SkeletonCurve.polyline``, through its via points);
- :func:`write_volume_ply`: a volume's occupied voxel centres, or its surface by marching cubes
  (scikit-image, the ``nssjax[mesh]`` extra).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError, NssjaxError
from ..kinematics.model import JOINT_BONES
from .atomic import atomic_open

__all__ = ["JOINT_EDGES", "write_curve_ply", "write_joints_ply", "write_ply", "write_volume_ply"]

JOINT_EDGES = JOINT_BONES  # the bones written as PLY edges (kinematics.model)

_PLY_TYPES = {"f8": "double", "i4": "int"}


def _file_axes(points_mm: np.ndarray, units: str, up: str) -> np.ndarray:
    from .trc import _convert

    return _convert(np.asarray(points_mm, dtype=np.float64), units, up)


def write_ply(
    path: str | os.PathLike,
    vertices: np.ndarray,
    *,
    edges: np.ndarray | None = None,
    faces: np.ndarray | None = None,
    properties: Mapping[str, np.ndarray] | None = None,
    comments: Sequence[str] = (),
) -> Path:
    """Write points ``vertices`` (N, 3) with optional per-vertex integer ``properties`` (N each),
    ``edges`` (E, 2) and triangles ``faces`` (F, 3), vertex indices from 0, as a binary PLY, atomically."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise InvalidInputError(f"PLY vertices must be finite with shape (N, 3), got {v.shape}")
    n = len(v)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    props = dict(properties or {})
    for name, values in props.items():
        a = np.asarray(values)
        if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer) or not name.isidentifier():
            raise InvalidInputError(f"PLY vertex property {name!r} must be {n} integers, got {a.shape} {a.dtype}")
        fields.append((name, "<i4"))
    verts = np.empty(n, dtype=fields)
    verts["x"], verts["y"], verts["z"] = v.T
    for name, values in props.items():
        verts[name] = values
    blocks = [verts.tobytes()]
    header = ["ply", "format binary_little_endian 1.0", *(f"comment {c}" for c in comments)]
    header += [f"element vertex {n}", *(f"property {_PLY_TYPES[t[1:]]} {name}" for name, t in fields)]
    for name, arr, width in (("edge", edges, 2), ("face", faces, 3)):
        if arr is None:
            continue
        a = np.asarray(arr)
        if a.ndim != 2 or a.shape[1] != width or (a.size and not np.issubdtype(a.dtype, np.integer)):
            raise InvalidInputError(f"PLY {name}s must be integer vertex indices, shape (K, {width}), got {a.shape}")
        if a.size and (a.min() < 0 or a.max() >= n):
            raise InvalidInputError(f"PLY {name}s index vertices outside 0..{n - 1}")
        if name == "edge":
            rows = np.empty(len(a), dtype=[("vertex1", "<i4"), ("vertex2", "<i4")])
            rows["vertex1"], rows["vertex2"] = a.T
            header += [f"element edge {len(a)}", "property int vertex1", "property int vertex2"]
        else:
            rows = np.empty(len(a), dtype=[("n", "u1"), ("vertex_indices", "<i4", (3,))])
            rows["n"], rows["vertex_indices"] = 3, a
            header += [f"element face {len(a)}", "property list uchar int vertex_indices"]
        blocks.append(rows.tobytes())
    header.append("end_header")
    if any("\n" in c for c in comments):
        raise InvalidInputError("PLY comments must be single lines")
    with atomic_open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        for b in blocks:
            f.write(b)
    return Path(path)


def _bone_index() -> np.ndarray:
    from ..kinematics.model import JOINT_NAMES

    return np.array([[JOINT_NAMES.index(a), JOINT_NAMES.index(b)] for a, b in JOINT_EDGES], dtype=np.int64)


def write_joints_ply(
    path: str | os.PathLike, motion, frame: int | None = None, *, units: str = "mm", up: str = "z"
) -> Path:
    """Write ``motion``'s joints and bones (:data:`JOINT_EDGES`) as a PLY: frame ``frame``, or with
    ``frame=None`` every frame in one file (frame ``t``'s joint ``j`` is vertex ``t * J + j``; the
    vertex properties ``frame`` and ``joint`` say which), atomically."""
    from ..kinematics.model import JOINT_NAMES

    joints = np.asarray(motion.joints, dtype=np.float64)
    T, J = joints.shape[:2]
    if frame is None:
        frames = np.arange(T)
    else:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or not (-T <= frame < T):
            raise InvalidInputError(f"frame must be an index into the motion's {T} frames, got {frame!r}")
        frames = np.array([int(frame) % T])
    pts = _file_axes(joints[frames].reshape(-1, 3), units, up)
    bones = _bone_index()
    edges = np.concatenate([bones + k * J for k in range(len(frames))]) if len(frames) else np.zeros((0, 2), int)
    comments = [
        f"nssjax joints, {len(frames)} frame(s) at {motion.fps:g} Hz, units {units}, up {up}",
        "joint " + " ".join(f"{j}={n}" for j, n in enumerate(JOINT_NAMES)),
    ]
    props = {"frame": np.repeat(frames, J), "joint": np.tile(np.arange(J), len(frames))}
    return write_ply(path, pts, edges=edges, properties=props, comments=comments)


def write_curve_ply(path: str | os.PathLike, curve, *, units: str = "mm", up: str = "z") -> Path:
    """Write a skeleton curve (``nssjax.Result.skeleton``) as PLY points and edges: its nodes first,
    then the via points its edges pass through (``SkeletonCurve.polyline``); vertex property ``node``
    is 1 for the curve's nodes, 0 for via points. Atomically."""
    pts, edges = curve.polyline()
    node = (np.arange(len(pts)) < curve.n_nodes).astype(np.int64)
    comments = [f"nssjax skeleton curve: {curve.n_nodes} nodes, {curve.n_limbs} limbs, units {units}, up {up}"]
    return write_ply(path, _file_axes(pts, units, up), edges=edges, properties={"node": node}, comments=comments)


def write_volume_ply(
    path: str | os.PathLike, volume, *, surface: bool = False, units: str = "mm", up: str = "z"
) -> Path:
    """Write a volume as a PLY, atomically: its occupied voxels' centres (world positions), or with
    ``surface=True`` the boundary of the occupied voxels as a triangle mesh by marching cubes at
    level 0.5 (scikit-image; ``pip install 'nssjax[mesh]'``), which lies half a voxel outside the
    centres of the outermost voxels."""
    occ = np.asarray(volume.occupancy, dtype=bool)
    if not surface:
        pts = np.asarray(volume.points(), dtype=np.float64)
        comments = [f"nssjax volume: {len(pts)} voxel centres, voxel {_voxel(volume)} mm, units {units}, up {up}"]
        return write_ply(path, _file_axes(pts, units, up), comments=comments)
    try:
        from skimage.measure import marching_cubes
    except ImportError as exc:
        raise NssjaxError("a PLY surface needs scikit-image: pip install 'nssjax[mesh]'") from exc
    if not occ.any():
        raise InvalidInputError("the volume has no occupied voxel: no surface to write")
    padded = np.pad(occ, 1).astype(np.float32)  # closed surfaces where the body touches the grid's edge
    verts, faces, _, _ = marching_cubes(padded, level=0.5, allow_degenerate=False)
    ijk = verts.astype(np.float64) - 1.0
    world = np.asarray(volume.origin, dtype=np.float64) + ijk * np.asarray(volume.voxel_size, dtype=np.float64)
    comments = [f"nssjax volume surface: marching cubes at 0.5 of {int(occ.sum())} voxels, units {units}, up {up}"]
    return write_ply(path, _file_axes(world, units, up), faces=faces.astype(np.int64), comments=comments)


def _voxel(volume) -> str:
    vs = np.asarray(volume.voxel_size, dtype=np.float64)
    return f"{vs[0]:g}" if np.all(vs == vs[0]) else "x".join(f"{x:g}" for x in vs)
