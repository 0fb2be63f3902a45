"""Camera calibration with OpenCV: intrinsics from chessboard / ChArUco views, extrinsics of
every camera of a rig in one world frame from a board that all of them see.

Boards: :class:`Chessboard` counts *inner* corners (``columns`` x ``rows``, OpenCV's
``patternSize``); :class:`CharucoBoard` counts *squares*. Board coordinates are the world
frame of an extrinsic calibration: origin at the first corner, x along a row, y along a
column, z = 0 on the board, mm. Reprojection errors are RMS over all corners, in pixels.

A chessboard whose corner grid looks the same after a half turn (``columns + rows`` even,
e.g. 8 x 6) has two valid corner orders; detectors pick either, so different cameras may put
the world origin at opposite corners. Pass ``orientation_prior`` (a rough rig, e.g. an older
calibration) to pick the order closest to it; ChArUco boards are never ambiguous.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import CalibrationError, InvalidInputError
from .cameras import Camera, Rig

__all__ = [
    "Chessboard",
    "CharucoBoard",
    "BoardView",
    "IntrinsicsResult",
    "PoseResult",
    "ExtrinsicsResult",
    "calibrate_intrinsics",
    "estimate_pose",
    "calibrate_extrinsics",
]

_SUBPIX = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


def _gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim != 2:
        raise InvalidInputError(f"an image must be (H, W) or (H, W, 3), got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


@dataclass(frozen=True)
class BoardView:
    """Corners of a board found in one image: ``object_points`` (M, 3) mm, ``image_points``
    (M, 2) px, in corresponding order."""

    object_points: np.ndarray
    image_points: np.ndarray


@dataclass(frozen=True)
class Chessboard:
    """A chessboard with ``columns`` x ``rows`` inner corners and squares of ``square_mm``."""

    columns: int
    rows: int
    square_mm: float

    def __post_init__(self):
        if self.columns < 2 or self.rows < 2:
            raise InvalidInputError("a chessboard needs at least 2 x 2 inner corners")
        if self.square_mm <= 0:
            raise InvalidInputError(f"square_mm must be positive, got {self.square_mm}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (int(self.columns), int(self.rows))

    @property
    def half_turn_symmetric(self) -> bool:
        return (self.columns + self.rows) % 2 == 0

    def object_points(self) -> np.ndarray:
        col, row = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        pts = np.stack([col.ravel(), row.ravel(), np.zeros(col.size)], axis=1)
        return pts * float(self.square_mm)

    def detect(self, image: np.ndarray) -> BoardView | None:
        """Corners in one image, or None. Tries ``findChessboardCornersSB``, then SB on a
        2x upsampled image (small, foreshortened boards), then the classic detector with
        sub-pixel refinement."""
        g = _gray(image)
        ok, c = cv2.findChessboardCornersSB(g, self.pattern_size, cv2.CALIB_CB_EXHAUSTIVE)
        if not ok:
            big = cv2.resize(g, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC)
            ok, c = cv2.findChessboardCornersSB(big, self.pattern_size, cv2.CALIB_CB_EXHAUSTIVE)
            if ok:
                c = (c.astype(np.float64) + 0.5) / 2.0 - 0.5
        if not ok:
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            ok, c = cv2.findChessboardCorners(g, self.pattern_size, flags)
            if ok:
                c = cv2.cornerSubPix(g, c.astype(np.float32), (5, 5), (-1, -1), _SUBPIX)
        if not ok:
            return None
        return BoardView(self.object_points(), np.asarray(c, dtype=np.float64).reshape(-1, 2))

    def texture(self, px_per_square: int = 40, margin_squares: float = 1.0) -> np.ndarray:
        """A printable image of the board (white margin), uint8; board origin = first inner
        corner at ``margin + 1`` squares from the top-left."""
        nx, ny = self.columns + 1, self.rows + 1
        m = int(round(margin_squares * px_per_square))
        img = np.full((ny * px_per_square + 2 * m, nx * px_per_square + 2 * m), 255, np.uint8)
        for j in range(ny):
            for i in range(nx):
                if (i + j) % 2 == 0:
                    y0, x0 = m + j * px_per_square, m + i * px_per_square
                    img[y0 : y0 + px_per_square, x0 : x0 + px_per_square] = 0
        return img


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board: ``squares_x`` x ``squares_y`` squares of ``square_mm`` with ArUco
    markers of ``marker_mm`` from the dictionary named ``dictionary`` (cv2.aruco.DICT_*)."""

    squares_x: int
    squares_y: int
    square_mm: float
    marker_mm: float
    dictionary: str = "DICT_4X4_50"
    min_corners: int = 6

    def __post_init__(self):
        if self.squares_x < 3 or self.squares_y < 3:
            raise InvalidInputError("a ChArUco board needs at least 3 x 3 squares")
        if not 0 < self.marker_mm < self.square_mm:
            raise InvalidInputError("marker_mm must be positive and smaller than square_mm")
        if not hasattr(cv2.aruco, self.dictionary):
            raise InvalidInputError(f"unknown ArUco dictionary {self.dictionary!r}")

    def board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), float(self.square_mm), float(self.marker_mm), d
        )

    def detect(self, image: np.ndarray) -> BoardView | None:
        """The ChArUco corners found in one image (at least ``min_corners``), or None."""
        g = _gray(image)
        board = self.board()
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(g)
        if ids is None or len(ids) < self.min_corners:
            return None
        obj, img = board.matchImagePoints(corners, ids)
        return BoardView(
            np.asarray(obj, dtype=np.float64).reshape(-1, 3),
            np.asarray(img, dtype=np.float64).reshape(-1, 2),
        )

    def texture(self, px_per_square: int = 60, margin_squares: float = 0.5) -> np.ndarray:
        m = int(round(margin_squares * px_per_square))
        size = (self.squares_x * px_per_square + 2 * m, self.squares_y * px_per_square + 2 * m)
        return self.board().generateImage(size, marginSize=m)


Board = Chessboard | CharucoBoard


def _texture_layout(board: Board, px_per_square: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Texture image, mm per texture pixel, and the texture pixel of board point (0, 0)."""
    if isinstance(board, Chessboard):
        tex = board.texture(px_per_square)
        m = px_per_square  # margin of one square
        origin = np.array([m + px_per_square, m + px_per_square], dtype=np.float64) - 0.5
    else:
        tex = board.texture(px_per_square)
        m = int(round(0.5 * px_per_square))
        origin = np.array([m, m], dtype=np.float64) - 0.5
    return tex, board.square_mm / px_per_square, origin


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=-1)))) if errors.size else float("nan")


@dataclass(frozen=True)
class IntrinsicsResult:
    """Intrinsic calibration: the camera (at the origin), RMS error, views tried / used."""

    camera: Camera
    rms_px: float
    n_tried: int
    n_used: int
    per_view_rms_px: tuple[float, ...]

    def __repr__(self) -> str:
        return (
            f"IntrinsicsResult(rms={self.rms_px:.3f} px, views used {self.n_used}/{self.n_tried}, "
            f"{self.camera!r})"
        )


def calibrate_intrinsics(
    images: Iterable[np.ndarray],
    board: Board,
    *,
    min_views: int = 4,
    flags: int = 0,
    name: str = "",
) -> IntrinsicsResult:
    """Calibrate K and distortion (k1, k2, p1, p2, k3) from views of a board.

    Raises:
        CalibrationError: the board was found in fewer than ``min_views`` images (the
            message says how many were tried and usable), or OpenCV failed.
    """
    views: list[BoardView] = []
    size = None
    n_tried = 0
    for img in images:
        n_tried += 1
        h, w = np.asarray(img).shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise InvalidInputError(f"image {n_tried - 1} is {w}x{h}, the first was {size[0]}x{size[1]}")
        v = board.detect(img)
        if v is not None and len(v.image_points) >= 6:
            views.append(v)
    if len(views) < min_views:
        raise CalibrationError(
            f"{type(board).__name__} found in {len(views)} of {n_tried} images; intrinsic "
            f"calibration needs at least {min_views} usable views (fill the image with the "
            "board at varied tilts)"
        )
    obj = [v.object_points.astype(np.float32) for v in views]
    img = [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in views]
    try:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    except cv2.error as exc:
        raise CalibrationError(
            f"cv2.calibrateCamera failed on {len(views)} usable of {n_tried} views: {exc}"
        ) from exc
    per_view = []
    for v, rv, tv in zip(views, rvecs, tvecs, strict=True):
        p, _ = cv2.projectPoints(v.object_points, rv, tv, K, dist)
        per_view.append(_rms(p.reshape(-1, 2) - v.image_points))
    cam = Camera(K, np.asarray(dist).reshape(-1), np.zeros(3), np.zeros(3), size, name=name)
    return IntrinsicsResult(cam, float(rms), n_tried, len(views), tuple(per_view))


@dataclass(frozen=True)
class PoseResult:
    """One camera's pose from a board: the posed camera, RMS over every detection used."""

    camera: Camera
    rms_px: float
    n_tried: int
    n_used: int
    flipped: bool = False  # corner order reversed to agree with the orientation prior


def _rotation_angle(r1: np.ndarray, r2: np.ndarray) -> float:
    R = cv2.Rodrigues(r1)[0] @ cv2.Rodrigues(r2)[0].T
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def _solve(obj, img, cam: Camera):
    ok, rv, tv = cv2.solvePnP(obj, img, cam.K, cam.dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    rv, tv = cv2.solvePnPRefineLM(obj, img, cam.K, cam.dist, rv, tv)
    return rv.reshape(3), tv.reshape(3)


def estimate_pose(
    camera: Camera,
    images: Iterable[np.ndarray],
    board: Board,
    *,
    prior: Camera | None = None,
) -> PoseResult:
    """Pose of ``camera`` (intrinsics kept) in the board's frame from images of a board that
    does not move (all detections are used together).

    Raises:
        CalibrationError: the board was not found in any image (says how many were tried).
    """
    views: list[BoardView] = []
    n_tried = 0
    for img in images:
        n_tried += 1
        v = board.detect(img)
        if v is not None:
            views.append(v)
    if not views:
        raise CalibrationError(
            f"camera {camera.name!r}: the {type(board).__name__} "
            f"{getattr(board, 'pattern_size', '')} was not found in any of the {n_tried} "
            "frames tried; check the board size (inner corners) or pick a clearer recording"
        )
    # One corner order for every detection: that of the first, per point.
    ref = views[0].image_points
    obj_all, img_all = [], []
    for v in views:
        pts = v.image_points
        if isinstance(board, Chessboard) and len(pts) == len(ref):
            if np.linalg.norm(pts[::-1] - ref) < np.linalg.norm(pts - ref):
                pts = pts[::-1]
        obj_all.append(v.object_points)
        img_all.append(pts)
    obj = np.concatenate(obj_all).astype(np.float64)
    img = np.concatenate(img_all).astype(np.float64)
    candidates = [(False, img)]
    if isinstance(board, Chessboard) and board.half_turn_symmetric:
        candidates.append((True, np.concatenate([p[::-1] for p in img_all])))
    best = None
    for flipped, im in candidates:
        sol = _solve(obj, im, camera)
        if sol is None:
            continue
        rv, tv = sol
        p, _ = cv2.projectPoints(obj, rv, tv, camera.K, camera.dist)
        rms = _rms(p.reshape(-1, 2) - im)
        score = _rotation_angle(rv, prior.rvec) if prior is not None else (0.0 if not flipped else 1.0)
        if best is None or score < best[0]:
            best = (score, flipped, rv, tv, rms)
    if best is None:
        raise CalibrationError(
            f"camera {camera.name!r}: solvePnP failed on the board found in {len(views)} of "
            f"{n_tried} frames"
        )
    _, flipped, rv, tv, rms = best
    return PoseResult(camera.with_pose(rv, tv), rms, n_tried, len(views), flipped)


@dataclass(frozen=True)
class ExtrinsicsResult:
    """Extrinsics of a rig: the cameras that were posed, RMS per camera, and per-camera
    errors (camera name -> message) where the board was not found."""

    rig: Rig | None
    poses: Mapping[str, PoseResult] = field(default_factory=dict)
    failures: Mapping[str, str] = field(default_factory=dict)

    @property
    def rms_px(self) -> dict[str, float]:
        return {k: v.rms_px for k, v in self.poses.items()}


def calibrate_extrinsics(
    cameras: Rig | Sequence[Camera],
    frames: Sequence[Iterable[np.ndarray]],
    board: Board,
    *,
    orientation_prior: Rig | None = None,
    require_all: bool = True,
) -> ExtrinsicsResult:
    """Pose every camera in the frame of one board seen by all (a still board on the floor).

    Args:
        cameras: the cameras with their intrinsics (their poses are replaced).
        frames: per camera, the images of the board (any iterable; a video reader works).
        orientation_prior: a rough rig with the same camera names, to resolve the corner order
            of half-turn-symmetric chessboards consistently across cameras.
        require_all: raise when any camera fails; with False, failures are reported in
            :attr:`ExtrinsicsResult.failures` and the rig holds the posed cameras only.
    """
    cams = list(cameras)
    if len(frames) != len(cams):
        raise InvalidInputError(f"{len(frames)} frame sources for {len(cams)} cameras")
    poses: dict[str, PoseResult] = {}
    failures: dict[str, str] = {}
    for i, (cam, imgs) in enumerate(zip(cams, frames, strict=True)):
        name = cam.name or f"cam{i + 1}"
        cam = cam.with_name(name)
        prior = None
        if orientation_prior is not None:
            prior = orientation_prior[name] if name in orientation_prior.names else orientation_prior[i]
        try:
            poses[name] = estimate_pose(cam, imgs, board, prior=prior)
        except CalibrationError as exc:
            failures[name] = str(exc)
    if failures and require_all:
        raise CalibrationError(
            f"extrinsics failed for {len(failures)} of {len(cams)} cameras: "
            + "; ".join(failures.values())
        )
    rig = Rig(tuple(p.camera for p in poses.values())) if poses else None
    return ExtrinsicsResult(rig, poses, failures)
