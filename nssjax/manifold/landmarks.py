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
    first = int(np.argmax(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1)))
    chosen[0] = first
    nearest = np.sum((pts - pts[first]) ** 2, axis=1)
    nearest[first] = -1.0  # chosen points are never chosen again (duplicates stay distinct)
    for i in range(1, L):
        nxt = int(np.argmax(nearest))
        chosen[i] = nxt
        np.minimum(nearest, np.sum((pts - pts[nxt]) ** 2, axis=1), out=nearest)
        nearest[nxt] = -1.0
    return chosen
