"""Bodies in one frame (step 1 and the splits of steps 2-3 of ``nssjax.sequence.subjects``): the
connected components large enough to be a body, the ghost pieces of the hull between them, the torso
cores of bodies standing side by side, and the geodesic split of one component between subjects."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jaxtyping import Float, Int
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from ..skeleton.ghosts import find_ghost_limbs, footprints
from ..types import Volume

__all__ = ["CORE_SHARE", "MIN_BODY_MM3", "body_cores", "split_joined"]

MIN_BODY_MM3 = 1.5e7
"""The smallest component (mm^3, 0.015 m^3) taken for a body: a fifth of the capsule body (0.085 m^3,
678 voxels at 50 mm), about a 15 kg child's volume. Stated, not fitted: set by the volumes of whole
bodies, not chosen on the evaluation clips."""

CORE_SHARE = 0.3
"""A core counts as a body's torso when it is at least this share of the largest core of its component."""

_REGISTER_STEPS = 6
"""Translation-only registration steps of each subject's predicted voxels into a joined component."""

_BOX_26 = np.ones((3, 3, 3), dtype=bool)
_HALF_26 = np.array([o for o in np.ndindex(3, 3, 3) if o > (1, 1, 1)]) - 1  # 13 of the 26 offsets


def _components(vol: Volume, min_voxels: int) -> tuple[np.ndarray, int, int]:
    """Per occupied voxel its body component (0..n-1) or -1; the count; voxels left out."""
    lab, n = ndimage.label(vol.occupancy, structure=_BOX_26)
    idx = vol.indices()
    comp = lab[idx[:, 0], idx[:, 1], idx[:, 2]] - 1
    sizes = np.bincount(comp, minlength=n) if n else np.zeros(0, dtype=np.int64)
    keep = np.flatnonzero(sizes >= min_voxels)
    remap = np.full(n, -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    out = remap[comp] if n else comp
    return out, len(keep), int(np.count_nonzero(out < 0))


def _drop_ghosts(vol: Volume, comp: np.ndarray, n: int, cameras, threshold: float) -> tuple[np.ndarray, int, int]:
    """``comp`` without the components that no camera sees apart from the others (see the module
    docstring), renumbered; the count left; the ghosts' voxels. At least one component is kept."""
    if cameras is None or n < 2 or threshold <= 0.0:
        return comp, n, 0
    body = comp >= 0
    uv, radius = footprints(cameras, vol.points()[body], vol.voxel_mm)
    report = find_ghost_limbs(uv, radius, comp[body], n, threshold, min_limbs=1)
    if not report.removed:
        return comp, n, 0
    remap = np.full(n + 1, -1, dtype=np.int64)  # remap[-1], the extra entry, keeps -1 (no body) -1
    kept = [j for j in range(n) if j not in report.removed]
    remap[kept] = np.arange(len(kept))
    ghost = np.isin(comp, report.removed)
    return remap[comp], len(kept), int(np.count_nonzero(ghost))


def _neighbour_graph(idx: Int[np.ndarray, "N 3"], vs: np.ndarray):
    """The 26-neighbour graph of voxels (grid indices), edges weighted by their length in mm."""
    lo = idx.min(axis=0) - 1
    dims = idx.max(axis=0) - lo + 2
    key = np.ravel_multi_index((idx - lo).T, dims)
    order = np.argsort(key)
    skey = key[order]
    rows, cols, w = [], [], []
    for o in _HALF_26:
        nk = np.ravel_multi_index((idx + o - lo).T, dims)
        pos = np.clip(np.searchsorted(skey, nk), 0, len(skey) - 1)
        hit = skey[pos] == nk
        rows.append(np.flatnonzero(hit))
        cols.append(order[pos[hit]])
        w.append(np.full(int(hit.sum()), float(np.linalg.norm(o * vs))))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    n = len(idx)
    return coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()


def _register(points, predicted: list[np.ndarray], h: float) -> list[np.ndarray]:
    """Each subject's predicted voxels moved (translation only) onto the joined component: in turn,
    every voxel goes to the nearest subject's voxels, then each subject's voxels move by the median
    offset to their nearest voxels among those given to it (pairs under 3 voxels apart)."""
    P = [p.copy() for p in predicted]
    for _ in range(_REGISTER_STEPS):
        d = np.stack([cKDTree(p).query(points)[0] for p in P], axis=1)
        a = np.argmin(d, axis=1)
        moved = False
        for k, p in enumerate(P):
            mine = points[a == k]
            if len(mine) < 4:
                continue
            dd, ii = cKDTree(mine).query(p)
            ok = dd < 3.0 * h
            if ok.sum() < 4:
                continue
            shift = np.median(mine[ii[ok]] - p[ok], axis=0)
            if np.linalg.norm(shift) > 0.1 * h:
                P[k] = p + shift
                moved = True
        if not moved:
            break
    return P


def split_joined(
    idx: Int[np.ndarray, "N 3"], points: Float[np.ndarray, "N 3"], predicted: Sequence[np.ndarray],
    voxel_mm: np.ndarray, margin_voxels: float = 1.0,
) -> Int[np.ndarray, " N"]:  # fmt: skip
    """Split one joined component between subjects: per voxel the index into ``predicted`` (each
    subject's predicted voxel centres, mm) of the subject it goes to.

    The predicted voxels are first registered onto the component (``_register``: translation only).
    Seeds of a subject: voxels within one voxel of its predicted voxels and ``margin_voxels``
    voxels nearer to them than to any other subject's (at least its one nearest voxel). The rest
    go to the subject whose seeds are nearest along the component (geodesic distance, 26-neighbour
    graph); voxels no seed reaches, to the subject whose predicted voxels are nearest."""
    vs = np.asarray(voxel_mm, dtype=np.float64)
    h = float(vs.max())
    predicted = _register(points, [np.asarray(p, dtype=np.float64) for p in predicted], h)
    d = np.stack([cKDTree(p).query(points)[0] for p in predicted], axis=1)  # (N, K)
    K = d.shape[1]
    seed_of = np.full(len(points), -1, dtype=np.int64)
    for k in range(K):
        others = np.delete(d, k, axis=1).min(axis=1) if K > 1 else np.full(len(points), np.inf)
        lead = others - d[:, k]
        mine = (d[:, k] <= 1.01 * h) & (lead >= margin_voxels * h)
        if not mine.any():
            mine = np.zeros(len(points), dtype=bool)
            mine[int(np.argmax(lead))] = True
        seed_of[mine & (seed_of < 0)] = k
    nearest = np.argmin(d, axis=1)
    seeds = np.flatnonzero(seed_of >= 0)
    graph = _neighbour_graph(np.asarray(idx), vs)
    dist, _, src = dijkstra(graph, directed=False, indices=seeds, return_predecessors=True, min_only=True)
    out = np.where(src >= 0, seed_of[np.clip(src, 0, None)], nearest)
    return np.where(np.isfinite(dist), out, nearest).astype(np.int64)


def body_cores(
    idx: Int[np.ndarray, "N 3"], points: Float[np.ndarray, "N 3"], voxel_mm: np.ndarray, depth_mm: float,
    apart_mm: float,
) -> list[np.ndarray]:  # fmt: skip
    """The torsos of the bodies one component holds side by side: the pieces left after eroding it
    ``depth_mm`` deep (at least one voxel), largest first, each kept when it is at least
    ``CORE_SHARE`` of the largest and ``apart_mm`` from every kept one horizontally. Limbs erode away
    and a body's chest and hips lie one above the other, so a single body keeps one core; two people
    touching hands or arms keep two, their torsos 0.6 m or more apart. Returns each core's voxel
    centres (mm), or ``[]`` for fewer than two."""
    if apart_mm <= 0 or len(idx) == 0:
        return []
    vs = np.asarray(voxel_mm, dtype=np.float64)
    k = max(1, int(round(depth_mm / float(vs.max()))))
    lo = idx.min(axis=0) - 1
    occ = np.zeros(tuple(idx.max(axis=0) - lo + 2), dtype=bool)
    occ[tuple((idx - lo).T)] = True
    lab, n = ndimage.label(ndimage.binary_erosion(occ, structure=_BOX_26, iterations=k), structure=_BOX_26)
    if n < 2:
        return []
    at = lab[tuple((idx - lo).T)]
    sizes = np.bincount(at, minlength=n + 1)[1:]
    kept: list[int] = []
    cents = {}
    for c in np.argsort(-sizes, kind="stable") + 1:
        if sizes[c - 1] < CORE_SHARE * sizes.max():
            break
        cents[c] = points[at == c].mean(axis=0)
        if all(np.hypot(*(cents[c] - cents[o])[:2]) >= apart_mm for o in kept):
            kept.append(int(c))
    return [points[at == c] for c in kept] if len(kept) >= 2 else []
