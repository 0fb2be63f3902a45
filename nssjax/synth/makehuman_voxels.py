"""The MakeHuman skin as voxels and as capsules: ``voxelize_mesh`` fills voxel centres inside
the skin by signed ray crossings along the three axes (majority vote; self-overlapping posed skin
counts as inside); ``fit_capsules`` gives the ground truth's capsules of a posed skin.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int

from .makehuman_body import MakeHumanBody
from .shapes import Capsules, segment_distance
from .skeleton import JOINTS, PARTS
from .voxelize import Grid

__all__ = ["voxelize_mesh", "fit_capsules"]

# capsules of the ground truth: (part, from joint, to joint); the torso has three
_CAPSULE_SEGMENTS: tuple[tuple[str, str, str], ...] = (
    ("head", "head", "head_top"), ("neck", "neck", "head"), ("torso", "pelvis", "neck"),
    ("torso", "neck", "l_shoulder"), ("torso", "neck", "r_shoulder"),
) + tuple(
    (f"{s}_{part}", f"{s}_{a}", f"{s}_{b}")
    for s in ("l", "r")
    for part, a, b in (("upper_arm", "shoulder", "elbow"), ("forearm", "elbow", "wrist"),
                       ("hand", "wrist", "hand_end"), ("thigh", "hip", "knee"),
                       ("shin", "knee", "ankle"), ("foot", "ankle", "toe"))
)  # fmt: skip


def _winding_along(tri: np.ndarray, grid: Grid, axis: int) -> np.ndarray:
    """Winding number of every voxel centre counted by signed crossings of rays along ``axis``."""
    perm = [(axis + 1) % 3, (axis + 2) % 3, axis]  # cyclic: keeps orientation
    P = tri[..., perm]
    org = np.asarray(grid.origin)[perm]
    vs = np.asarray(grid.voxel_size)[perm]
    nx, ny, nz = (grid.shape[i] for i in perm)
    q = (P[..., :2] - org[:2]) / vs[:2]  # (F, 3, 2) in column units
    lo = np.maximum(np.ceil(q.min(axis=1)).astype(np.int64), 0)
    hi = np.minimum(np.floor(q.max(axis=1)).astype(np.int64), [nx - 1, ny - 1])
    n = np.maximum(hi - lo + 1, 0)
    count = n[:, 0] * n[:, 1]
    f = np.repeat(np.arange(len(tri)), count)
    r = np.arange(f.size) - np.repeat(np.cumsum(count) - count, count)
    ci = lo[f, 0] + r // n[f, 1]
    cj = lo[f, 1] + r % n[f, 1]
    a, b, c = q[f, 0], q[f, 1], q[f, 2]
    pt = np.stack([ci, cj], axis=1).astype(np.float64)

    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    area = cross(b - a, c - a)
    sgn = np.sign(area)
    w = [cross(b - pt, c - pt), cross(c - pt, a - pt), cross(a - pt, b - pt)]
    hit = area != 0
    for wi, (x, y) in zip(w, ((b, c), (c, a), (a, b)), strict=True):
        # a column on an edge belongs to exactly one of the two triangles sharing it (the
        # top-left rule on the edge's direction with the triangle turned counter-clockwise;
        # edge functions of a shared edge are exact negatives of each other)
        d = (y - x) * sgn[:, None]
        owned = (d[:, 1] < 0) | ((d[:, 1] == 0) & (d[:, 0] > 0))
        hit &= (wi * sgn > 0) | ((wi == 0) & owned)
    w0, w1, w2 = w
    f, ci, cj = f[hit], ci[hit], cj[hit]
    w0, w1, w2, area, sgn = w0[hit], w1[hit], w2[hit], area[hit], sgn[hit]
    z = (w0 * P[f, 0, 2] + w1 * P[f, 1, 2] + w2 * P[f, 2, 2]) / area
    k0 = np.clip(np.floor((z - org[2]) / vs[2]).astype(np.int64) + 1, 0, nz)
    # entering (outward normal against the ray) counts +1, leaving -1
    delta = np.bincount((ci * ny + cj) * (nz + 1) + k0, weights=-sgn, minlength=nx * ny * (nz + 1))
    wind = np.cumsum(delta.reshape(nx, ny, nz + 1), axis=2)[..., :nz]
    return np.moveaxis(wind, (0, 1, 2), perm)


def voxelize_mesh(
    vertices: Float[np.ndarray, "V 3"], triangles: Int[np.ndarray, "F 3"], grid: Grid
) -> Bool[np.ndarray, "X Y Z"]:
    """Voxel centres inside a closed, outward-oriented triangle mesh.

    Inside means a positive winding number along at least two of the three axis rays (a ray
    grazing an edge miscounts along one axis only); where the posed skin overlaps itself the
    winding number is 2, still inside.
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    votes = sum((_winding_along(tri, grid, ax) > 0.5).astype(np.int8) for ax in range(3))
    return votes >= 2


def _vertex_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """A third of the area of the triangles around each vertex (the skin's area per vertex)."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    third = np.linalg.norm(np.cross(b - a, c - a), axis=1) / 6.0
    return np.bincount(triangles.ravel(), weights=np.repeat(third, 3), minlength=len(vertices))


def fit_capsules(
    body: MakeHumanBody, vertices: Float[np.ndarray, "V 3"], joints: Float[np.ndarray, "21 3"]
) -> Capsules:
    """One capsule per part along its link of canonical joints (three for the torso: the spine
    and the two clavicles), radius the mean distance of the part's skin to the segment.

    The mean is over skin area, not vertices: the face holds a third of the mesh's vertices.
    Torso skin counts for the nearest of its three segments.
    """
    ix = JOINTS.index
    a = np.array([joints[ix(s[1])] for s in _CAPSULE_SEGMENTS])
    b = np.array([joints[ix(s[2])] for s in _CAPSULE_SEGMENTS])
    lab = np.array([PARTS.index(s[0]) for s in _CAPSULE_SEGMENTS])
    area = _vertex_areas(vertices, body.triangles)
    radius = np.zeros(len(lab))
    for part in np.unique(lab):
        ks = np.flatnonzero(lab == part)
        mine = body.part_labels == part
        d = segment_distance(vertices[mine], a[ks], b[ks])
        near = np.argmin(d, axis=1)
        for m, k in enumerate(ks):
            sel = near == m
            radius[k] = np.average(d[sel, m], weights=area[mine][sel]) if sel.any() else d[:, m].min()
    return Capsules(a, b, np.maximum(radius, 1e-6), lab, PARTS)
