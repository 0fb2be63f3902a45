"""Geometry shared by the stages (NumPy, host side): no nssjax imports, so any layer may use it.

Points are ``(N, 3)`` arrays in mm; a segment ``k`` runs from ``a[k]`` to ``b[k]`` (``a == b``: a point).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

__all__ = ["segment_distance"]


def segment_distance(
    points: Float[np.ndarray, "N 3"], a: Float[np.ndarray, "K 3"], b: Float[np.ndarray, "K 3"]
) -> Float[np.ndarray, "N K"]:
    """Euclidean distance from every point to every segment ``a[k] -> b[k]``."""
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    a = np.asarray(a, dtype=np.float64)[None]
    ab = np.asarray(b, dtype=np.float64)[None] - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)
