"""Virtual camera rigs and exact silhouettes of synthetic bodies.

World frame: Z up, mm. :func:`three_sided_rig` places ``n`` cameras on three sides of a box
capture volume (front = -Y side, left = -X, right = +X) like the paper's rig, each aimed at
the box centre with a focal length that fits the whole box in its 320x240 image.

Silhouettes (bool ``(H, W)``, True on the body):
- :func:`render_capsules` is exact per pixel: the ray through a pixel centre (lens
  distortion inverted with ``cv2.undistortPoints``) hits the body when it passes within a
  capsule's radius of its segment. ``coverage="any"`` marks pixels whose footprint touches
  the body (the ray test with the radius grown by half a pixel's diagonal at that depth),
  like a camera whose background subtraction keeps partly covered pixels.
- :func:`render_mesh` projects a triangle mesh's vertices (``cv2.projectPoints``) and fills
  every triangle (``cv2.fillConvexPoly``, 1/16 px precision); triangles with a vertex behind
  the camera are skipped.
- :func:`render_plane` renders a textured plane (a calibration board) through a camera.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from ..capture.cameras import Camera, Rig
from ..errors import InvalidInputError
from .shapes import Capsules

__all__ = [
    "look_at",
    "three_sided_rig",
    "ring_rig",
    "pixel_rays",
    "render_capsules",
    "render_mesh",
    "render_silhouettes",
    "render_plane",
]


def look_at(centre, target, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` world -> camera of a camera at ``centre`` looking at ``target``, image rows
    pointing along ``-up``."""
    c = np.asarray(centre, dtype=np.float64)
    f = np.asarray(target, dtype=np.float64) - c
    f /= np.linalg.norm(f)
    r = np.cross(f, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(r) < 1e-9:
        raise InvalidInputError("camera looks along the up direction; choose another target")
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    R = np.stack([r, d, f])
    return R, -R @ c


def three_sided_rig(
    n: int = 8,
    *,
    bounds=((-2000.0, -2000.0, 0.0), (2000.0, 2000.0, 2500.0)),
    image_size: tuple[int, int] = (320, 240),
    standoff_mm: float = 2500.0,
    heights=(0.4, 0.9),
    fill: float = 0.95,
    dist=None,
) -> Rig:
    """``n`` cameras on the front, left and right sides of the box ``bounds`` (mm, Z up).

    Cameras stand ``standoff_mm`` outside the box, spread along each side, at heights
    alternating between the fractions ``heights`` of the box height, all aimed at the box
    centre; the focal length puts the whole box inside ``fill`` of the image.
    """
    if n < 1:
        raise InvalidInputError(f"a rig needs at least one camera, got n={n}")
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    if np.any(hi <= lo):
        raise InvalidInputError("bounds must be (lower corner, upper corner) with upper > lower")
    centre = (lo + hi) / 2
    half = (hi - lo) / 2
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    w, h = image_size
    sides = [i % 3 for i in range(n)]  # 0 front, 1 left, 2 right
    cams = []
    for i in range(n):
        side = sides[i]
        k = sum(1 for j in range(i) if sides[j] == side)
        m = sides.count(side)
        along = (k + 1) / (m + 1) * 2 - 1  # in (-1, 1) along the side
        z = lo[2] + heights[i % len(heights)] * (hi[2] - lo[2])
        if side == 0:
            pos = (centre[0] + 0.8 * along * half[0], lo[1] - standoff_mm, z)
        elif side == 1:
            pos = (lo[0] - standoff_mm, centre[1] + 0.8 * along * half[1], z)
        else:
            pos = (hi[0] + standoff_mm, centre[1] - 0.8 * along * half[1], z)
        R, t = look_at(pos, centre)
        pc = corners @ R.T + t
        if np.any(pc[:, 2] <= 0):
            raise InvalidInputError("the standoff is too small: the box reaches behind a camera")
        xn = np.abs(pc[:, 0] / pc[:, 2]).max()
        yn = np.abs(pc[:, 1] / pc[:, 2]).max()
        f = fill * min((w / 2) / xn, (h / 2) / yn)
        K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
        d = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
        cams.append(Camera(K, d, R, t, (w, h), name=f"cam{i + 1}"))
    return Rig(tuple(cams))


def ring_rig(
    centre,
    n: int = 4,
    *,
    distance_mm: float = 4000.0,
    height_mm: float = 1900.0,
    image_size: tuple[int, int] = (360, 640),
    focal_px: float | None = None,
) -> Rig:
    """``n`` cameras around ``centre`` (world mm) at azimuths 45 + k 360/n degrees,
    ``distance_mm`` away at ``height_mm``, each aimed at ``centre``: the layout of a lab rig
    such as the shared 4-camera recording's (portrait 1080 x 1920 cameras 3.5-4.5 m away at
    1.7-2.1 m, f = 1680 px; the default is that rig at a third of its resolution)."""
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    w, h = (int(s) for s in image_size)
    if n < 1 or w < 1 or h < 1 or not distance_mm > 0:
        raise InvalidInputError(f"ring_rig needs n >= 1, a positive image size and distance; got {n}, {image_size}")
    f = 1680.0 * h / 1920.0 if focal_px is None else float(focal_px)
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    cams = []
    for i in range(n):
        a = np.pi / 4 + 2 * np.pi * i / n
        pos = np.array([c[0] + distance_mm * np.cos(a), c[1] + distance_mm * np.sin(a), height_mm])
        R, t = look_at(pos, c)
        cams.append(Camera(K, np.zeros(5), R, t, (w, h), name=f"ring{i + 1}"))
    return Rig.of(cams)


@functools.lru_cache(maxsize=8)
def _camera_rays(key: bytes, K: tuple, dist: tuple, size: tuple, offsets: tuple) -> np.ndarray:
    """Unit rays ``(S, H, W, 3)`` in the camera frame (depend on intrinsics only)."""
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    dist = np.asarray(dist, dtype=np.float64)
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    out = []
    for du, dv in offsets:
        pix = np.stack([u + du, v + dv], axis=-1).reshape(-1, 2)
        if dist.size and np.any(dist != 0):
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
            xy = cv2.undistortPoints(pix.reshape(-1, 1, 2), K, dist, None, None, None, crit)
            ray = np.c_[xy.reshape(-1, 2), np.ones(len(pix))]
        else:
            ray = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(K).T
            ray *= np.sign(ray[:, 2:3])  # a mirroring K keeps rays pointing forward
        out.append((ray / np.linalg.norm(ray, axis=1, keepdims=True)).reshape(h, w, 3))
    arr = np.stack(out)
    arr.flags.writeable = False
    return arr


def pixel_rays(camera: Camera, offsets=((0.0, 0.0),)) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre (3,) and unit world ray directions ``(S, H, W, 3)`` through each pixel
    centre plus each sub-pixel offset, lens distortion inverted."""
    offs = tuple((float(a), float(b)) for a, b in offsets)
    key = camera.K.tobytes() + camera.dist.tobytes()
    rays = _camera_rays(
        key, tuple(camera.K.ravel()), tuple(camera.dist), (camera.width, camera.height), offs
    )
    world = (rays.reshape(-1, 3) @ camera.R).reshape(rays.shape)  # R^T on row vectors
    return camera.center, world


def _ray_segment_distance(o, d, a, b):
    """Distance between rays ``o + s d`` (s >= 0; d unit, (P, 3)) and segments a->b (K, 3):
    (P, K), and the ray parameter of the closest point."""
    u = b - a  # (K, 3)
    w0 = o[None, :] - a  # (K, 3)
    aa = 1.0
    bb = d @ u.T  # (P, K)
    cc = np.sum(u * u, axis=1)[None]  # (1, K)
    dd = d @ w0.T  # (P, K)
    ee = np.sum(u * w0, axis=1)[None]
    denom = aa * cc - bb * bb
    parallel = denom < 1e-9 * np.maximum(cc, 1e-12)
    # segment parameter first (clamped), then the ray parameter for it, then re-clamp
    tn = np.where(parallel, 0.0, (aa * ee - bb * dd) / np.where(parallel, 1.0, denom))
    t = np.clip(tn, 0.0, 1.0)
    cc_safe = np.where(cc > 0, cc, 1.0)
    s = np.maximum(bb * t - dd, 0.0)  # ray parameter for the clamped t (aa = 1)
    t = np.clip(np.where(cc > 0, (bb * s + ee) / cc_safe, 0.0), 0.0, 1.0)
    s = np.maximum(bb * t - dd, 0.0)
    diff = (o[None, None] + s[..., None] * d[:, None, :]) - (a[None] + t[..., None] * u[None])
    return np.linalg.norm(diff, axis=-1), s


def _pixel_window(camera: Camera, lo: np.ndarray, hi: np.ndarray, margin: int = 3):
    """Rows and columns (slices) of the image that a box's projection can touch, or None
    for the whole image (box reaching behind the camera)."""
    # a 9x9x9 lattice of the box: with lens distortion its outline bends between corners
    t = np.linspace(0.0, 1.0, 9)
    g = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    pts = lo + g * (hi - lo)
    if np.any(camera.to_camera(pts)[:, 2] <= 1e-6):
        return slice(0, camera.height), slice(0, camera.width)
    uv = camera.project(pts)
    c0, r0 = np.floor(uv.min(axis=0)).astype(int) - margin
    c1, r1 = np.ceil(uv.max(axis=0)).astype(int) + margin + 1
    return (
        slice(int(np.clip(r0, 0, camera.height)), int(np.clip(r1, 0, camera.height))),
        slice(int(np.clip(c0, 0, camera.width)), int(np.clip(c1, 0, camera.width))),
    )


def render_capsules(camera: Camera, body: Capsules, *, coverage: str = "center") -> np.ndarray:
    """Exact silhouette of a union of capsules (see the module docstring)."""
    if coverage not in ("center", "any"):
        raise InvalidInputError(f"coverage must be 'center' or 'any', got {coverage!r}")
    o, dirs = pixel_rays(camera)
    f = min(abs(camera.K[0, 0]), abs(camera.K[1, 1]))
    lo, hi = body.bounds()
    if coverage == "any":
        depth = np.linalg.norm(np.stack([lo, hi]) - o, axis=1).max()
        grow = depth * np.sqrt(0.5) / f
        lo, hi = lo - grow, hi + grow
    rows, cols = _pixel_window(camera, lo, hi)
    d = dirs[0][rows, cols].reshape(-1, 3)
    hit = np.zeros(len(d), dtype=bool)
    chunk = 1 << 16
    for s0 in range(0, len(d), chunk):
        dist, s = _ray_segment_distance(o, d[s0 : s0 + chunk], body.a, body.b)
        r = body.radius[None]
        if coverage == "any":
            r = r + s * (np.sqrt(0.5) / f)  # half a pixel's diagonal at the depth reached
        hit[s0 : s0 + chunk] = np.any(dist <= r, axis=1)
    out = np.zeros((camera.height, camera.width), dtype=bool)
    out[rows, cols] = hit.reshape(rows.stop - rows.start, cols.stop - cols.start)
    return out


def render_mesh(camera: Camera, vertices, faces) -> np.ndarray:
    """Silhouette of a mesh: vertices (V, 3) mm, faces (F, 3) triangles or (F, 4) quads
    (split into two triangles each) as vertex indices."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidInputError(f"vertices must be (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] not in (3, 4) or not np.issubdtype(f.dtype, np.integer):
        raise InvalidInputError(
            f"faces must be (F, 3) or (F, 4) integer vertex indices, got {f.shape} {f.dtype}"
        )
    if f.shape[1] == 4:
        f = np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise InvalidInputError("faces index vertices that do not exist")
    front = camera.to_camera(v)[:, 2] > 1e-6
    uv = camera.project(v)
    keep = np.all(front[f], axis=1)
    img = np.zeros((camera.height, camera.width), dtype=np.uint8)
    tri = np.round(uv[f[keep]] * 16).astype(np.int64)  # (F', 3, 2) in 1/16 px
    lim = 16 * 4 * max(camera.width, camera.height)
    tri = tri[np.all(np.abs(tri) < lim, axis=(1, 2))].astype(np.int32)
    for t in tri:
        cv2.fillConvexPoly(img, t, 255, lineType=cv2.LINE_8, shift=4)
    return img > 0


def render_silhouettes(rig: Rig, body, *, coverage: str = "center") -> list[np.ndarray]:
    """Per camera silhouette of ``body``: Capsules, or a ``(vertices, faces)`` mesh."""
    if isinstance(body, Capsules):
        return [render_capsules(c, body, coverage=coverage) for c in rig]
    if isinstance(body, tuple) and len(body) == 2:
        return [render_mesh(c, *body) for c in rig]
    raise InvalidInputError("body must be Capsules or a (vertices, faces) mesh")


def render_plane(
    camera: Camera,
    texture: np.ndarray,
    mm_per_px: float,
    origin_px,
    rvec,
    tvec,
    *,
    background: int = 128,
    supersample: int = 2,
) -> np.ndarray:
    """Grey image of a textured plane (board frame: z = 0, board point (0, 0) at texture
    pixel ``origin_px``; ``rvec``, ``tvec`` board -> camera) seen by ``camera``."""
    R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    board_cam = camera.with_pose(R, t)
    n = int(supersample)
    offs = [((i + 0.5) / n - 0.5, (j + 0.5) / n - 0.5) for i in range(n) for j in range(n)]
    o, dirs = pixel_rays(board_cam, offs)
    acc = np.zeros((camera.height, camera.width), dtype=np.float64)
    tex = np.asarray(texture, dtype=np.float32)
    org = np.asarray(origin_px, dtype=np.float64)
    for d in dirs:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -o[2] / d[..., 2]
        p = o[None, None, :2] + s[..., None] * d[..., :2]
        valid = np.isfinite(s) & (s > 0)
        mx = np.where(valid, org[0] + p[..., 0] / mm_per_px, -1e6).astype(np.float32)
        my = np.where(valid, org[1] + p[..., 1] / mm_per_px, -1e6).astype(np.float32)
        acc += cv2.remap(
            tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background
        )
    return np.clip(np.rint(acc / len(dirs)), 0, 255).astype(np.uint8)
