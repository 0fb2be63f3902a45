"""Ghost limbs of a visual hull, told apart from the body's limbs by what only they explain.

A hull carved from a few silhouettes holds *ghosts*: regions inside every camera's silhouette
cone that the body does not fill (two legs seen by four cameras carve up to four "legs"; an arm
held out carves wedges beside it). NSS gives each a limb of its own, so the curve has six to
nine limbs where the body has five.

The test is the one that defines a ghost: a region is a ghost when every camera's view of it
is already explained by the rest of the hull. Per camera, each occupied voxel is splatted as a
disc of its projected size (``footprint``) on a grid of cells; a cell is *exclusive* to a limb
when only that limb's voxels cover it. A limb's *exclusivity* is, in its best camera, the
share of its covered cells that are exclusive to it: the body's own limbs are seen apart from
the rest of the body by at least one camera of a rig around it (0.6-0.95 on the shared
4-camera recording), ghosts by none (0.0-0.3). Limbs are removed one at a time, least
exclusive first (removing a ghost can only make the others more exclusive), while the least
exclusive is below the threshold; their voxels leave the volume and NSS runs again on the
rest (``nssjax.run(..., cameras=rig)``).

Shapes: ``uv`` (C, N, 2) pixel coordinates of the N voxel centres in each of C cameras,
``radius_px`` (C, N) each voxel's projected half-size in pixels, ``labels`` (N,) the limb of
each voxel (``SkeletonCurve.branch`` of its node; -1 trunk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError

__all__ = ["GhostReport", "HullBeside", "footprints", "limb_exclusivity", "find_ghost_limbs"]

CELL_PX_MIN = 1.0
"""The splatting grid's cell in pixels at least (the images' own pixels)."""


@dataclass(frozen=True)
class GhostReport:
    """What the ghost test found on one curve: per limb its exclusivity (best camera) before
    any removal, and the limbs removed (in removal order) with their exclusivity then."""

    exclusivity: Float[np.ndarray, " L"]
    removed: tuple[int, ...]
    removed_exclusivity: tuple[float, ...]
    threshold: float


def _cells(uv: np.ndarray, radius: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Flat cell ids covered by each voxel's disc, and which voxel each belongs to."""
    c = uv / cell
    r = radius / cell
    R = int(np.ceil(max(float(r.max(initial=0.0)), 0.5)))
    dy, dx = np.mgrid[-R : R + 1, -R : R + 1]
    base = np.round(c)
    cu = base[:, :1] + dx.ravel()[None]
    cv = base[:, 1:] + dy.ravel()[None]
    inside = (cu - c[:, :1]) ** 2 + (cv - c[:, 1:]) ** 2 <= (r[:, None] + 0.5) ** 2
    lo_u, lo_v = cu.min(), cv.min()
    width = int(cu.max() - lo_u) + 1
    ids = ((cv - lo_v) * width + (cu - lo_u)).astype(np.int64)
    owner = np.broadcast_to(np.arange(len(uv))[:, None], ids.shape)
    return ids[inside], owner[inside]


def limb_exclusivity(
    uv: Float[np.ndarray, "C N 2"],
    radius_px: Float[np.ndarray, "C N"],
    labels: Int[np.ndarray, " N"],
    n_limbs: int,
    *,
    keep: Int[np.ndarray, " N"] | None = None,
) -> Float[np.ndarray, "C L"]:
    """Per camera and limb, the share of the limb's covered cells that only it covers.

    ``keep`` (bool, N) leaves voxels out (removed ghosts); a limb with no voxel gets 0.
    """
    uv = np.asarray(uv, dtype=np.float64)
    radius_px = np.asarray(radius_px, dtype=np.float64)
    labels = np.asarray(labels)
    if uv.ndim != 3 or uv.shape[2] != 2 or radius_px.shape != uv.shape[:2] or labels.shape != uv.shape[1:2]:
        raise InvalidInputError(
            f"ghost test needs uv (C, N, 2), radius_px (C, N) and labels (N,); got {uv.shape}, "
            f"{radius_px.shape}, {labels.shape}"
        )
    use = np.ones(len(labels), bool) if keep is None else np.asarray(keep, bool)
    out = np.zeros((uv.shape[0], n_limbs))
    lab = labels[use]
    for c in range(uv.shape[0]):
        r = radius_px[c, use]
        ok = np.isfinite(r) & np.all(np.isfinite(uv[c, use]), axis=1)
        if not ok.any():
            continue
        cell = max(CELL_PX_MIN, float(np.median(r[ok])) / 2.0)
        ids, owner = _cells(uv[c, use][ok], r[ok], cell)
        owner_lab = lab[ok][owner] + 1  # 0 = trunk
        # each (cell, voxel) pair once: a cell's total is how many voxels cover it, and a
        # (cell, label) pair is exclusive when that label's voxels are all of them (cells are
        # flat ids in the discs' bounding box, so counts are dense)
        total = np.bincount(ids)
        per = np.bincount(ids * (n_limbs + 1) + owner_lab, minlength=total.size * (n_limbs + 1))
        per = per.reshape(total.size, n_limbs + 1)[:, 1:]
        covered = np.count_nonzero(per, axis=0)
        exclusive = np.count_nonzero((per > 0) & (per == total[:, None]), axis=0)
        out[c] = np.divide(exclusive, covered, out=np.zeros(n_limbs), where=covered > 0)
    return out


def find_ghost_limbs(
    uv: Float[np.ndarray, "C N 2"],
    radius_px: Float[np.ndarray, "C N"],
    labels: Int[np.ndarray, " N"],
    n_limbs: int,
    threshold: float,
    *,
    min_limbs: int = 0,
) -> GhostReport:
    """Remove the least exclusive limb while its exclusivity (best camera) is below
    ``threshold`` and more than ``min_limbs`` limbs are left; see the module docstring."""
    if not 0.0 <= threshold <= 1.0:
        raise InvalidInputError(f"ghost threshold must be in [0, 1], got {threshold}")
    labels = np.asarray(labels)
    keep = np.ones(len(labels), bool)
    first = limb_exclusivity(uv, radius_px, labels, n_limbs).max(axis=0) if n_limbs else np.zeros(0)
    ex = first.copy()
    removed: list[int] = []
    removed_ex: list[float] = []
    alive = list(range(n_limbs))
    while len(alive) > min_limbs and alive:
        k = min(alive, key=lambda j: ex[j])
        if ex[k] >= threshold:
            break
        removed.append(k)
        removed_ex.append(float(ex[k]))
        alive.remove(k)
        keep &= labels != k
        if not alive:
            break
        ex = limb_exclusivity(uv, radius_px, labels, n_limbs, keep=keep).max(axis=0)
    return GhostReport(first, tuple(removed), tuple(removed_ex), float(threshold))


@dataclass(frozen=True, eq=False)
class HullBeside:
    """``cameras`` for a volume that is one body cut out of a larger hull (one subject of several,
    ``nssjax.sequence.subjects``): the rig it was carved with and the voxel centres ``points``
    ``(M, 3)`` (mm) of the rest of that frame's hull. The ghost test counts them as covering the
    views and never removes them: a ghost limb that the other bodies' silhouettes carved beside this
    body is seen apart from this body alone, not from the whole hull."""

    cameras: object
    points: Float[np.ndarray, "M 3"]

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise InvalidInputError("HullBeside.points must be finite (M, 3) voxel centres in mm")
        object.__setattr__(self, "points", pts)


def footprints(cameras, points: np.ndarray, voxel_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Each point's pixel ``(C, N, 2)`` in each camera and the projected half-size ``(C, N)`` of a
    voxel of ``voxel_mm`` there (NaN where the camera does not see it); ``cameras`` is a
    ``nssjax.capture.Rig`` or any sequence of its cameras."""
    uv = np.full((len(cameras), len(points), 2), np.nan)
    radius = np.full((len(cameras), len(points)), np.nan)
    for c, cam in enumerate(cameras):
        p, seen = cam.project_visible(points)
        depth = cam.to_camera(points)[:, 2]
        uv[c, seen] = p[seen]
        radius[c, seen] = 0.5 * voxel_mm * float(np.sqrt(cam.K[0, 0] * cam.K[1, 1])) / depth[seen]
    return uv, radius
