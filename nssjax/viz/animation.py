"""An animation of a recovered skeleton beside its input volumes (GIF; MP4 when ffmpeg is on PATH).

Plain arrays in, so any source of postures can use it: ``volumes`` is a sequence of ``T``
:class:`~nssjax.Volume`, ``segments`` a ``(T, B, 2, 3)`` array of body axes in mm (proximal,
distal end), ``radii`` ``(B,)`` or ``(T, B)`` cylinder radii in mm. With body ``names`` (e.g.
:data:`nssjax.kinematics.body.BODIES`) the bodies get the figures' colours and a body named
``"head"`` is drawn as a sphere around its distal end. A frame whose segments are NaN (a
failed frame) is drawn without a skeleton when ``allow_missing=True``.
"""

from __future__ import annotations

import numbers
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError, NssjaxError
from ..io.atomic import atomic_path
from ..types import Volume
from .plotting import FRONT, axes3d, draw_bodies, marker_size, new_figure, scatter, set_limits, subsample

__all__ = ["animate", "mp4_available"]


def mp4_available() -> bool:
    """True when MP4 can be written (matplotlib finds ffmpeg on PATH)."""
    from matplotlib import animation

    return shutil.which("ffmpeg") is not None and animation.writers.is_available("ffmpeg")


def _write_gif(path: Path, fig, draw, T: int, fps: float) -> None:
    """Render every frame on the Agg canvas and write them with Pillow (one palette per frame)."""
    from PIL import Image

    frames = []
    for t in range(T):
        draw(t)
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()))
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)),
                   loop=0)  # fmt: skip


def _check(volumes, segments, radii, fps, labels, titles, ground_truth_joints, names, allow_missing):
    if not isinstance(fps, numbers.Real) or isinstance(fps, bool) or not np.isfinite(fps) or fps <= 0:
        raise InvalidInputError(f"fps must be a positive number of frames per second, got {fps!r}")
    volumes = list(volumes)
    T = len(volumes)
    if T == 0:
        raise InvalidInputError("animate needs at least one frame")
    for t, v in enumerate(volumes):
        if not isinstance(v, Volume):
            raise InvalidInputError(f"volumes[{t}] must be an nssjax.Volume, got {type(v).__name__}")
    try:
        segs = np.asarray(segments, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError("segments must be a (T, B, 2, 3) array of numbers in mm") from exc
    if segs.ndim != 4 or segs.shape[2:] != (2, 3):
        raise InvalidInputError(f"segments must have shape (T, B, 2, 3), got {segs.shape}")
    if segs.shape[0] != T:
        raise InvalidInputError(f"{T} volumes but segments for {segs.shape[0]} frames: give one per volume")
    B = segs.shape[1]
    bad = ~np.isfinite(segs)
    if np.any(np.isinf(segs)) or (np.any(bad) and not allow_missing):
        frames = sorted({int(t) for t in np.nonzero(bad)[0]})
        raise InvalidInputError(
            f"segments are not finite in frame(s) {frames[:10]}{'...' if len(frames) > 10 else ''}; "
            f"mark failed frames with NaN and pass allow_missing=True to draw them without a skeleton"
        )
    r = None
    if radii is not None:
        r = np.asarray(radii, dtype=np.float64)
        if r.shape == (B,):
            r = np.broadcast_to(r, (T, B))
        if r.shape != (T, B):
            raise InvalidInputError(f"radii must have shape ({B},) or ({T}, {B}), got {np.shape(radii)}")
        if np.any(np.isinf(r)) or np.any(r[np.isfinite(r)] < 0) or (np.any(np.isnan(r)) and not allow_missing):
            raise InvalidInputError("radii must be finite and >= 0 mm (NaN only with allow_missing=True)")
    if names is not None and len(names) != B:
        raise InvalidInputError(f"{len(names)} body names for {B} bodies")
    if titles is not None and len(titles) != T:
        raise InvalidInputError(f"{len(titles)} titles for {T} frames")
    if labels is not None:
        if len(labels) != T:
            raise InvalidInputError(f"{len(labels)} label grids for {T} frames")
        for t, (lab, v) in enumerate(zip(labels, volumes, strict=True)):
            if np.shape(lab) != tuple(v.shape):
                raise InvalidInputError(f"labels[{t}] has shape {np.shape(lab)}, its volume {tuple(v.shape)}")
    gt = None
    if ground_truth_joints is not None:
        gt = np.asarray(ground_truth_joints, dtype=np.float64)
        if gt.ndim != 3 or gt.shape[0] != T or gt.shape[2] != 3:
            raise InvalidInputError(f"ground_truth_joints must have shape ({T}, J, 3), got {gt.shape}")
    return volumes, segs, r, gt


def animate(
    path: str | os.PathLike,
    volumes: Sequence[Volume],
    segments,
    radii=None,
    *,
    fps: float,
    names: Sequence[str] | None = None,
    labels: Sequence[np.ndarray] | None = None,
    titles: Sequence[str] | None = None,
    ground_truth_joints=None,
    allow_missing: bool = False,
    view: tuple[float, float] = FRONT,
    max_points: int | None = 3000,
    dpi: int = 80,
) -> Path:
    """Write an animation: each frame's input volume (voxel centres; coloured by ``labels``,
    grids of the volume's shape, when given) beside the recovered skeleton (segments and joints,
    cylinders with ``radii``; ground-truth joints as crosses when given), on one fixed set of
    equal axes. ``path`` ends in ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg on PATH, see
    :func:`mp4_available`). The file appears atomically: a failed write leaves nothing behind.

    Raises InvalidInputError on mismatched lengths or shapes, non-finite segments (unless
    ``allow_missing``), an unknown suffix or MP4 without ffmpeg.
    """
    from matplotlib import animation

    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InvalidInputError(f"animate writes .gif or .mp4 files, got {target.name!r}")
    if suffix == ".mp4" and not mp4_available():
        raise InvalidInputError("writing MP4 needs ffmpeg on PATH, and it was not found; write a .gif instead")
    volumes, segs, r, gt = _check(volumes, segments, radii, fps, labels, titles, ground_truth_joints, names,
                                  allow_missing)  # fmt: skip
    T = len(volumes)
    head = list(names).index("head") if names is not None and "head" in names else None

    pts = [np.asarray(v.points(), dtype=np.float64) for v in volumes]
    keeps = [subsample(len(p), max_points, seed=t) for t, p in enumerate(pts)]
    cols = []
    if labels is not None:
        import matplotlib

        tab20 = matplotlib.colormaps["tab20"]
        for v, lab, k in zip(volumes, labels, keeps, strict=True):
            idx = v.indices()[k]
            cols.append(np.array(tab20(np.mod(np.asarray(lab)[idx[:, 0], idx[:, 1], idx[:, 2]], 20))))
    everything = [p for p in pts if len(p)] + [segs.reshape(-1, 3)[np.all(np.isfinite(segs.reshape(-1, 3)), axis=1)]]
    allp = np.concatenate(everything) if everything else np.zeros((1, 3))
    if not len(allp):
        allp = np.zeros((1, 3))
    vox = max(v.voxel_mm for v in volumes)
    rmax = float(np.nanmax(r)) if r is not None and np.any(np.isfinite(r)) else 0.0
    lo, hi = allp.min(0), allp.max(0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + max(vox, rmax)

    fig = new_figure(8.0, 4.4, dpi=dpi)
    s = marker_size(fig, 2, half, vox)

    def draw(t: int):
        fig.clear()
        ax = axes3d(fig, 1, 2, 1, view=view, title="input volume")
        p = pts[t][keeps[t]]
        grow = min(3.0, np.sqrt(len(pts[t]) / max(len(p), 1)))  # fewer points drawn larger: no see-through holes
        scatter(ax, p, cols[t] if cols else (0.12, 0.47, 0.71, 1.0), s * grow, alpha=0.5)
        set_limits(ax, allp, half, centre)
        ax = axes3d(fig, 1, 2, 2, view=view, title="recovered skeleton")
        ok = np.all(np.isfinite(segs[t]), axis=(1, 2))
        if np.any(ok):
            hc = segs[t, head, 1] if head is not None else None
            draw_bodies(ax, segs[t], None if r is None else r[t], names, head_centre=hc, alpha=0.45)
        else:
            ax.text2D(0.5, 0.5, "no posture", transform=ax.transAxes, ha="center", fontsize=10)
        if gt is not None:
            g = gt[t][np.all(np.isfinite(gt[t]), axis=1)]
            ax.scatter(g[:, 0], g[:, 1], g[:, 2], c="tab:red", marker="x", s=18, depthshade=False)
        set_limits(ax, allp, half, centre)
        label = titles[t] if titles is not None else f"frame {t + 1}/{T}"
        fig.suptitle(f"{label}  ({t / fps:.2f} s)", fontsize=10)
        fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9, wspace=0.0)

    try:
        with atomic_path(target, suffix=suffix) as tmp:
            if suffix == ".gif":
                _write_gif(tmp, fig, draw, T, fps)
            else:
                writer = animation.FFMpegWriter(fps=fps)
                with writer.saving(fig, str(tmp), dpi):
                    for t in range(T):
                        draw(t)
                        writer.grab_frame()
    except OSError as exc:
        raise NssjaxError(f"could not write animation {target}: {exc}") from exc
    finally:
        fig.clear()
    return target
