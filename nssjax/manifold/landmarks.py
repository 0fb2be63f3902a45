"""Landmark choice (MaxMin / farthest point) and exact distances from landmarks.

MaxMin [deSilva2004]: the first landmark is the point farthest from the centroid (lowest index
on ties); each next one is the point whose distance to its nearest chosen landmark is largest.
Distances for the choice are Euclidean (``L`` passes over ``N`` points, milliseconds), which on
a voxel body spreads landmarks over every limb; the distances *from* the landmarks are exact
graph geodesics (:func:`nssjax.manifold.geodesic.from_sources`).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError

__all__ = ["maxmin_landmarks"]


def maxmin_landmarks(points: Float[np.ndarray, "N 3"], n_landmarks: int) -> Int[np.ndarray, " L"]:
    """Deterministic farthest-point choice of ``n_landmarks`` distinct point indices."""
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if int(n_landmarks) != n_landmarks or n_landmarks < 1:
        raise InvalidInputError(f"landmarks must be a positive integer, got {n_landmarks!r}")
    L = int(n_landmarks)
    if L > n:
        raise InvalidInputError(f"asked for {L} landmarks but the graph has only {n} points")
    chosen = np.empty(L, dtype=np.int64)
    # one contiguous array per axis: the per-pick update is then 3 fused passes over N floats
    # instead of a strided (N, 3) reduction (5x faster at 22k points), with the same float64
    # sums in the same order ((dx^2 + dy^2) + dz^2), so the same picks
    x, y, z = (np.ascontiguousarray(pts[:, i]) for i in range(3))
    c = pts.mean(axis=0)
    first = int(np.argmax((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2))
    chosen[0] = first
    nearest = np.empty(n)
    tmp = np.empty(n)
    _sqdist(x, y, z, first, nearest, tmp)
    nearest[first] = -1.0  # chosen points are never chosen again (duplicates stay distinct)
    d = np.empty(n)
    for i in range(1, L):
        nxt = int(np.argmax(nearest))
        chosen[i] = nxt
        _sqdist(x, y, z, nxt, d, tmp)
        np.minimum(nearest, d, out=nearest)
        nearest[nxt] = -1.0
    return chosen


def _sqdist(x, y, z, j: int, out: np.ndarray, tmp: np.ndarray) -> None:
    """``out[i] = (x_i - x_j)^2 + (y_i - y_j)^2 + (z_i - z_j)^2`` without temporaries."""
    np.subtract(x, x[j], out=out)
    np.multiply(out, out, out=out)
    np.subtract(y, y[j], out=tmp)
    np.multiply(tmp, tmp, out=tmp)
    np.add(out, tmp, out=out)
    np.subtract(z, z[j], out=tmp)
    np.multiply(tmp, tmp, out=tmp)
    np.add(out, tmp, out=out)
