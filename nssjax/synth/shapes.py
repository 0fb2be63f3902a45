"""Analytic body primitives: capsules (segments with a radius), in mm.

A body surface made of ``K`` capsules: capsule ``k`` is every point within ``radius[k]`` of
the segment ``a[k] -> b[k]``; ``label[k]`` is the body part it belongs to (an index into
``part_names``). A sphere is a capsule with ``a == b``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..geometry import segment_distance

__all__ = ["Capsules", "segment_distance"]


@dataclass(frozen=True, eq=False)
class Capsules:
    """``K`` capsules with a body-part label each; positions in mm."""

    a: Float[np.ndarray, "K 3"]
    b: Float[np.ndarray, "K 3"]
    radius: Float[np.ndarray, " K"]
    label: Int[np.ndarray, " K"]
    part_names: tuple[str, ...]

    def __post_init__(self):
        for name in ("a", "b"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ValueError(f"Capsules.{name} must be (K, 3), got {arr.shape}")
            object.__setattr__(self, name, arr)
        r = np.asarray(self.radius, dtype=np.float64)
        lab = np.asarray(self.label, dtype=np.int64)
        k = self.a.shape[0]
        if self.b.shape != (k, 3) or r.shape != (k,) or lab.shape != (k,):
            raise ValueError("Capsules a, b, radius and label must describe the same K capsules")
        if np.any(r <= 0) or not np.all(np.isfinite(r)):
            raise ValueError("Capsules radii must be positive and finite")
        if k and (lab.min() < 0 or lab.max() >= len(self.part_names)):
            raise ValueError("Capsules labels must index part_names")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "label", lab)
        object.__setattr__(self, "part_names", tuple(self.part_names))

    @property
    def n(self) -> int:
        return self.a.shape[0]

    def signed_distance(self, points: Float[np.ndarray, "N 3"]) -> Float[np.ndarray, "N K"]:
        """Per capsule signed distance (negative inside) of every point."""
        return segment_distance(points, self.a, self.b) - self.radius[None]

    def contains(self, points: Float[np.ndarray, "N 3"]) -> np.ndarray:
        """True for points inside at least one capsule."""
        return np.any(self.signed_distance(points) <= 0.0, axis=1)

    def bounds(self) -> Float[np.ndarray, "2 3"]:
        lo = np.minimum(self.a, self.b) - self.radius[:, None]
        hi = np.maximum(self.a, self.b) + self.radius[:, None]
        return np.stack([lo.min(axis=0), hi.max(axis=0)])

    def volume_mm3(self) -> Float[np.ndarray, " K"]:
        """Analytic volume of each capsule on its own (overlaps counted twice)."""
        length = np.linalg.norm(self.b - self.a, axis=1)
        return np.pi * self.radius**2 * length + 4.0 / 3.0 * np.pi * self.radius**3

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Capsules:
        """Rigidly moved copy: ``x -> R x + t``."""
        R = np.asarray(rotation, dtype=np.float64)
        t = np.asarray(translation, dtype=np.float64)
        return Capsules(self.a @ R.T + t, self.b @ R.T + t, self.radius, self.label, self.part_names)
