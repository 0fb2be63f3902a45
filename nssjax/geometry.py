"""Geometry shared by the stages (NumPy, host side): no nssjax imports, so any layer may use it.

Points are ``(N, 3)`` arrays in mm; a segment ``k`` runs from ``a[k]`` to ``b[k]`` (``a == b``: a point).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

__all__ = ["angle_deg", "line_distance", "segment_distance", "unit", "unit_or_none"]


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


def unit(v: Float[np.ndarray, " 3"]) -> Float[np.ndarray, " 3"]:
    """``v`` scaled to length 1 (a near-zero vector is returned as it is)."""
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def unit_or_none(v: Float[np.ndarray, " 3"]) -> Float[np.ndarray, " 3"] | None:
    """``v`` scaled to length 1, or None for a (near-)zero vector (no direction to follow)."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else None


def angle_deg(u: Float[np.ndarray, " 3"], v: Float[np.ndarray, "K 3"]) -> Float[np.ndarray, " K"]:
    """Angle between ``u`` and each row of ``v``, in degrees."""
    nu = np.linalg.norm(u)
    nv = np.linalg.norm(v, axis=-1)
    c = (v @ u) / np.maximum(nu * nv, 1e-12)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def line_distance(
    points: Float[np.ndarray, "N 3"], a: Float[np.ndarray, " 3"], b: Float[np.ndarray, " 3"]
) -> Float[np.ndarray, " N"]:
    """Distance of each point to the infinite line through ``a`` and ``b``."""
    d = unit(b - a)
    rel = points - a
    return np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=-1)
