"""Calibrated pinhole cameras with OpenCV distortion, and rigs of several cameras.

Vocabulary and shapes (lengths in mm, the world frame right-handed):
- ``K`` (3, 3) intrinsic matrix; ``dist`` (0, 4, 5, 8, 12 or 14,) OpenCV distortion
  coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]])``;
- ``rvec`` (3,) Rodrigues rotation and ``tvec`` (3,) translation, world -> camera:
  ``x_cam = R x_world + t``; the camera centre is ``-R^T t``;
- ``image_size`` is ``(width, height)`` in pixels, OpenCV's order; pixel ``(u, v)`` has its
  centre at integer coordinates (column ``u``, row ``v``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from jaxtyping import Bool, Float

from ..errors import InvalidInputError
from ..types import frozen

__all__ = ["Camera", "Rig"]

_DIST_LENGTHS = (0, 4, 5, 8, 12, 14)


def _frozen(arr: np.ndarray) -> np.ndarray:
    return frozen(arr, np.float64)


def _rotation_to_rvec(rotation) -> np.ndarray:
    r = np.asarray(rotation, dtype=np.float64)
    if r.size == 3:
        return r.reshape(3)
    if r.shape == (3, 3):
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise InvalidInputError("rotation matrix must be orthonormal with determinant +1")
        rvec, _ = cv2.Rodrigues(r)
        return rvec.reshape(3)
    raise InvalidInputError(
        f"rotation must be a Rodrigues vector (3,) or a matrix (3, 3), got shape {r.shape}"
    )


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera (immutable).

    Args:
        K: (3, 3) intrinsic matrix.
        dist: OpenCV distortion coefficients (any of 0, 4, 5, 8, 12, 14 numbers).
        rvec: rotation world -> camera, a Rodrigues vector (3,) or a rotation matrix (3, 3).
        tvec: translation world -> camera (3,), mm.
        image_size: ``(width, height)`` in pixels, or None where a file does not say (set it
            with :meth:`with_image_size` before projecting into images or carving).
        name: a label for messages and rig files.
    """

    K: Float[np.ndarray, "3 3"]
    dist: Float[np.ndarray, " D"] = field(default_factory=lambda: np.zeros(0))
    rvec: Float[np.ndarray, " 3"] = field(default_factory=lambda: np.zeros(3))
    tvec: Float[np.ndarray, " 3"] = field(default_factory=lambda: np.zeros(3))
    image_size: tuple[int, int] | None = None
    name: str = ""

    def __post_init__(self):
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise InvalidInputError(f"camera {self.name!r}: K must be a finite (3, 3) matrix")
        if K[0, 0] == 0 or K[1, 1] == 0 or K[1, 0] != 0 or not np.allclose(K[2], (0, 0, 1)):
            raise InvalidInputError(
                f"camera {self.name!r}: K must be upper triangular with non-zero focal lengths "
                f"and last row (0, 0, 1), got {K.tolist()}"
            )
        dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if dist.size not in _DIST_LENGTHS or not np.all(np.isfinite(dist)):
            raise InvalidInputError(
                f"camera {self.name!r}: distortion must have one of {_DIST_LENGTHS} finite "
                f"coefficients, got {dist.size}"
            )
        opencv_k = K[0, 0] > 0 and K[1, 1] > 0 and K[0, 1] == 0
        if not opencv_k and np.any(dist != 0):
            raise InvalidInputError(
                f"camera {self.name!r}: a K with skew or a negative (mirroring) focal length is "
                "only supported without distortion (OpenCV's model has neither)"
            )
        rvec = _rotation_to_rvec(self.rvec)
        tvec = np.asarray(self.tvec, dtype=np.float64).reshape(-1)
        if tvec.shape != (3,) or not np.all(np.isfinite(np.r_[rvec, tvec])):
            raise InvalidInputError(f"camera {self.name!r}: tvec must be 3 finite numbers (mm)")
        size = self.image_size
        if size is not None:
            size = tuple(int(s) for s in size)
            if len(size) != 2 or min(size) < 1:
                raise InvalidInputError(
                    f"camera {self.name!r}: image_size must be (width, height) > 0, got {size}"
                )
        object.__setattr__(self, "K", _frozen(K))
        object.__setattr__(self, "dist", _frozen(dist))
        object.__setattr__(self, "rvec", _frozen(rvec))
        object.__setattr__(self, "tvec", _frozen(tvec))
        object.__setattr__(self, "image_size", size)
        object.__setattr__(self, "name", str(self.name))

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_projection(
        cls, P, image_size: tuple[int, int] | None = None, *, name: str = ""
    ) -> Camera:
        """Split a 3x4 projection matrix ``P ~ K [R | t]`` (no distortion) into a camera.

        Uses ``cv2.decomposeProjectionMatrix``. The overall scale of ``P`` is free; its sign
        is taken as given: points the camera sees have ``(P X)_3 > 0`` (pass ``-P`` for
        matrices of the other convention). When ``det P[:, :3] < 0`` the matrix includes a
        reflection (oxford_dino's do); it is kept in ``K`` as a negative ``fy`` (mirrored
        rows), so that ``R`` stays a rotation. The result reproduces ``P`` up to scale.
        """
        P = np.asarray(P, dtype=np.float64)
        if P.shape != (3, 4) or not np.all(np.isfinite(P)):
            raise InvalidInputError(f"a projection matrix must be finite (3, 4), got {P.shape}")
        M = P[:, :3]
        if abs(np.linalg.det(M)) < 1e-12 * np.abs(M).max() ** 3:
            raise InvalidInputError("projection matrix has a singular left 3x3 block")
        K, R = cv2.decomposeProjectionMatrix(P)[:2]
        # RQ leaves signs free: make K's diagonal positive, then move a reflection (det R < 0)
        # into K's second column.
        S = np.diag(np.sign(np.diag(K)))
        K, R = K @ S, S @ R
        if np.linalg.det(R) < 0:
            F = np.diag([1.0, -1.0, 1.0])
            K, R = K @ F, F @ R
        t = np.linalg.solve(K, P[:, 3])
        K = K / K[2, 2]
        return cls(K, np.zeros(0), R, t, image_size, name=name)

    def with_image_size(self, image_size: tuple[int, int]) -> Camera:
        return Camera(self.K, self.dist, self.rvec, self.tvec, image_size, self.name)

    def with_pose(self, rvec, tvec) -> Camera:
        """Same intrinsics, new extrinsics."""
        return Camera(self.K, self.dist, rvec, tvec, self.image_size, self.name)

    def with_name(self, name: str) -> Camera:
        return Camera(self.K, self.dist, self.rvec, self.tvec, self.image_size, name)

    # -- derived quantities --------------------------------------------------------------
    @property
    def R(self) -> Float[np.ndarray, "3 3"]:
        return cv2.Rodrigues(self.rvec)[0]

    @property
    def center(self) -> Float[np.ndarray, " 3"]:
        """Camera centre in world mm."""
        return -self.R.T @ self.tvec

    @property
    def P(self) -> Float[np.ndarray, "3 4"]:
        """Projection matrix ``K [R | t]`` (ignores distortion)."""
        return self.K @ np.hstack([self.R, self.tvec[:, None]])

    @property
    def width(self) -> int:
        return self._size()[0]

    @property
    def height(self) -> int:
        return self._size()[1]

    def _size(self) -> tuple[int, int]:
        if self.image_size is None:
            raise InvalidInputError(
                f"camera {self.name!r} has no image size; set it with "
                "camera.with_image_size((width, height)) (or read it from the video)"
            )
        return self.image_size

    # -- projection ----------------------------------------------------------------------
    def to_camera(self, points: Float[np.ndarray, "N 3"]) -> Float[np.ndarray, "N 3"]:
        """World points (mm) in this camera's frame (z = depth along the optical axis)."""
        p = _points(points)
        R, t = self.R, self.tvec
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        # elementwise, so that a point's result does not depend on the batch it came in
        return np.stack([R[i, 0] * x + R[i, 1] * y + R[i, 2] * z + t[i] for i in range(3)], axis=1)

    def _pinhole(self, pc: np.ndarray) -> np.ndarray:
        """Pixels of camera-frame points by the distortion-free pinhole formula."""
        K = self.K
        x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (K[0, 0] * x + K[0, 1] * y + K[0, 2] * z) / z
            v = (K[1, 1] * y + K[1, 2] * z) / z
        return np.stack([u, v], axis=1)

    def project(self, points: Float[np.ndarray, "N 3"]) -> Float[np.ndarray, "N 2"]:
        """Pixel coordinates (u, v) of world points, distortion included (cv2.projectPoints).

        Points behind the camera get coordinates too (OpenCV does not check): use
        :meth:`sees` to know which projections mean anything.
        """
        p = _points(points)
        if len(p) == 0:
            return np.zeros((0, 2))
        if not self._opencv_k:
            # skew / mirrored K (only without distortion): the pinhole formula itself.
            return self._pinhole(self.to_camera(p))
        uv, _ = cv2.projectPoints(p, self.rvec, self.tvec, self.K, self.dist)
        return uv.reshape(-1, 2)

    @property
    def _opencv_k(self) -> bool:
        return bool(self.K[0, 0] > 0 and self.K[1, 1] > 0 and self.K[0, 1] == 0)

    def sees(self, points: Float[np.ndarray, "N 3"]) -> Bool[np.ndarray, " N"]:
        """True where a world point is in this camera's view.

        A point is in view when it lies in front of the camera (depth > 0), its undistorted
        normalized coordinates fall inside the field of view (the image border mapped through
        the inverse distortion) and its distorted pixel lies inside the image. The middle
        test matters with strong radial distortion: the polynomial model folds far-off-axis
        points back into the image, and those projections are meaningless.
        """
        return self.project_visible(points)[1]

    def project_visible(
        self, points: Float[np.ndarray, "N 3"]
    ) -> tuple[Float[np.ndarray, "N 2"], Bool[np.ndarray, " N"]]:
        """``(uv, seen)``: :meth:`project` and :meth:`sees` in one pass (``uv`` is -1 where
        the point is outside the field of view)."""
        pts = _points(points)
        p = self.to_camera(pts)
        in_fov = self._front_and_fov(p)
        uv = np.full((len(p), 2), -1.0)
        if np.any(in_fov):
            if self._opencv_k:
                uv[in_fov] = self.project(pts[in_fov])
            else:
                uv[in_fov] = self._pinhole(p[in_fov])
        return uv, in_fov & self.in_image(uv)

    def in_image(self, uv: Float[np.ndarray, "N 2"]) -> Bool[np.ndarray, " N"]:
        """True where pixel coordinates fall on the image (nearest pixel centre inside)."""
        w, h = self._size()
        return (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)

    def _front_and_fov(self, p: np.ndarray) -> np.ndarray:
        """Camera-frame points in front of the camera and inside the field of view."""
        self._size()
        z = p[:, 2]
        front = z > 1e-9
        if self.dist.size and np.any(self.dist != 0):
            # without distortion projection is a homography: the image test is exact
            xy = p[:, :2] / np.where(front, z, 1.0)[:, None]
            return front & self._in_fov(xy)
        return front

    def _in_fov(self, xy: np.ndarray) -> np.ndarray:
        """Normalized coordinates inside the undistorted image border.

        The border, mapped through the inverse distortion, is star-shaped around its centroid;
        a point is inside when its distance from the centroid is at most the border's at its
        angle (the border sampled at 1024 points, linearly interpolated in angle).
        """
        pole, angle, radius = self._border_polar()
        d = xy - pole
        a = np.arctan2(d[:, 1], d[:, 0])
        r = np.hypot(d[:, 0], d[:, 1])
        return r <= np.interp(a, angle, radius, period=2 * np.pi) * (1 + 1e-9)

    def _border_polar(self) -> tuple[np.ndarray, np.ndarray]:
        cache = self.__dict__.get("_polar_cache")
        if cache is None:
            w, h = self._size()
            n = 256
            us = np.linspace(-0.5, w - 0.5, n)
            vs = np.linspace(-0.5, h - 0.5, n)
            border = np.concatenate(
                [
                    np.stack([us, np.full(n, -0.5)], 1),
                    np.stack([np.full(n, w - 0.5), vs], 1),
                    np.stack([us[::-1], np.full(n, h - 0.5)], 1),
                    np.stack([np.full(n, -0.5), vs[::-1]], 1),
                ]
            )
            if self.dist.size and np.any(self.dist != 0):
                crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
                und = cv2.undistortPoints(
                    border.reshape(-1, 1, 2), self.K, self.dist, None, None, None, crit
                ).reshape(-1, 2)
            else:
                x = np.c_[border, np.ones(len(border))] @ np.linalg.inv(self.K).T
                und = x[:, :2] / x[:, 2:3]
            pole = und.mean(axis=0)
            d = und - pole
            angle = np.arctan2(d[:, 1], d[:, 0])
            order = np.argsort(angle)
            cache = (pole, angle[order], np.hypot(d[order, 0], d[order, 1]))
            object.__setattr__(self, "_polar_cache", cache)
        return cache

    def __repr__(self) -> str:
        f = f"f=({self.K[0, 0]:.1f}, {self.K[1, 1]:.1f})"
        c = f"c=({self.K[0, 2]:.1f}, {self.K[1, 2]:.1f})"
        return f"Camera({self.name!r}, {f}, {c}, size={self.image_size}, centre={self.center.round(1).tolist()})"


def _points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"points must have shape (N, 3) in mm, got {p.shape}")
    return np.ascontiguousarray(p)


@dataclass(frozen=True, eq=False)
class Rig:
    """Several cameras in one world frame (immutable, ordered)."""

    cameras: tuple[Camera, ...]

    def __post_init__(self):
        cams = tuple(self.cameras)
        if not cams:
            raise InvalidInputError("a rig needs at least one camera")
        for i, c in enumerate(cams):
            if not isinstance(c, Camera):
                raise InvalidInputError(f"rig entry {i} is a {type(c).__name__}, not a Camera")
        named = [c if c.name else c.with_name(f"cam{i + 1}") for i, c in enumerate(cams)]
        names = [c.name for c in named]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"camera names in a rig must be unique, got {names}")
        object.__setattr__(self, "cameras", tuple(named))

    @classmethod
    def of(cls, cameras: Iterable[Camera]) -> Rig:
        return cls(tuple(cameras))

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self.cameras)

    def __getitem__(self, i: int | str) -> Camera:
        if isinstance(i, str):
            for c in self.cameras:
                if c.name == i:
                    return c
            raise KeyError(f"no camera named {i!r} in rig {self.names}")
        return self.cameras[i]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def with_image_sizes(self, sizes: Sequence[tuple[int, int]]) -> Rig:
        if len(sizes) != len(self):
            raise InvalidInputError(f"{len(sizes)} image sizes for {len(self)} cameras")
        return Rig(tuple(c.with_image_size(s) for c, s in zip(self.cameras, sizes, strict=True)))

    def __repr__(self) -> str:
        return f"Rig({len(self)} cameras: {', '.join(self.names)})"
