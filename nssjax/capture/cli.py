"""``nssjax capture RIG VIDEOS... [--masks D... | --background BG...] [--bounds ...] -o volumes.npz``.

Reads a rig (any rig file :func:`nssjax.capture.formats.read_rig` accepts), one video file or
image folder per camera in the rig's order, and makes one silhouette per camera and frame:
from ``--masks`` (a folder of per-frame mask images per camera, from any segmenter), from
``--background`` (one empty-scene video per camera and a background model), or, with
neither, by the plate-free method (:func:`nssjax.capture.plate_free.plate_free_masks`). Without
``--bounds`` the capture volume is found from the silhouettes of a few frames
(:func:`nssjax.capture.bounds.auto_bounds`) and printed for reuse. Every selected frame is carved
on the grid at ``--voxel-mm`` and the sequence is written with :func:`nssjax.io.save_sequence`,
with its capture record (rig, videos, frame indices, mask folders) for ``nssjax run --overlay``.

Settings: ``--config FILE.toml`` reads the ``[capture]`` table of a settings file
(:mod:`nssjax.settings_file`: voxel size, frame counts, ``k``, ``min_views``, the silhouette and
plate-free settings); the command-line options override it.

Exit status: 0 done, 1 an error nssjax explains (bad input, unreadable files), 2 a usage error
(argparse), 130 interrupted. Results (the file written) go to stdout; diagnostics and warnings
to stderr (``--quiet``: warnings only).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError, NssjaxError

__all__ = ["add_parser", "main"]


def _slice(text: str) -> slice:
    try:
        parts = [int(p) if p else None for p in text.split(":")]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected START:STOP[:STEP] frame numbers, got {text!r}") from exc
    if not 1 <= len(parts) <= 3:
        raise argparse.ArgumentTypeError(f"expected START:STOP[:STEP], got {text!r}")
    if len(parts) == 1:
        return slice(parts[0], parts[0] + 1 if parts[0] is not None else None)
    s = slice(*parts)
    if (s.start or 0) < 0 or (s.stop is not None and s.stop < 0) or (s.step is not None and s.step < 1):
        raise argparse.ArgumentTypeError(f"frame numbers must be >= 0 and the step >= 1, got {text!r}")
    return s


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``capture`` sub-command on an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "capture",
        help="carve voxel volumes from calibrated multi-camera videos",
        description=(
            "Silhouettes (from mask folders, an empty-scene video per camera, or by default the plate-free "
            "method) and look-up-table voxel carving of every selected frame: a voxel is occupied when at "
            "least K of the cameras that see it (default: all) put it inside their silhouette. Writes a "
            "(T, X, Y, Z) volume sequence .npz with its capture record, for `nssjax run`."
        ),
    )
    p.add_argument(
        "rig", type=Path, help="rig file (TOML, .qca.txt, EasyMocap, .yml/.xml) or folder of camN/config.xml"
    )
    p.add_argument("videos", type=Path, nargs="+", help="one video file or image folder per camera, in the rig's order")
    sil = p.add_mutually_exclusive_group()
    sil.add_argument(
        "--masks",
        type=Path,
        nargs="+",
        metavar="DIR",
        help="one folder of per-frame mask images per camera (image i = frame i; nonzero = person)",
    )
    sil.add_argument("--background", type=Path, nargs="+", metavar="BG", help="one empty-scene video per camera")
    p.add_argument(
        "--bounds",
        type=float,
        nargs=6,
        default=None,
        metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
        help="capture volume in world mm (lower and upper corner); default: found from the silhouettes",
    )
    p.add_argument(
        "--bounds-frames", type=int, default=None, help="frames whose silhouettes find the bounds (default 5)"
    )
    p.add_argument("--scale", type=float, default=None, help="the videos are the calibrated images resized by this")
    p.add_argument("--voxel-mm", type=float, default=None, help="voxel edge in mm (default 50, the paper's)")
    p.add_argument("-k", type=int, default=None, help="silhouettes that must agree (default: all that see)")
    p.add_argument(
        "--min-views", type=int, default=None,
        help="cameras that must see a voxel (default: all but one, at least 2: a voxel that only two of four "
        "cameras see is a wedge that two silhouettes alone bound)",
    )  # fmt: skip
    p.add_argument("--frames", type=_slice, default=slice(None), help="START:STOP[:STEP] of the videos")
    p.add_argument("--background-frames", type=int, default=None, help="empty-scene frames to model (default 25)")
    p.add_argument(
        "--plate-free-frames", type=int, default=None, metavar="N",
        help="plate-free default: frames spread over the whole video that teach it the background, besides "
        "the selected ones (default 30)",
    )  # fmt: skip
    p.add_argument(
        "--method", choices=("median", "mog2", "knn"), default=None,
        help="background model of --background: per-pixel median (default), OpenCV's MOG2 or KNN",
    )
    p.add_argument("--fps", type=float, default=None, help="frame rate stored (default: the video's / step)")
    p.add_argument(
        "--config", type=Path, default=None, metavar="FILE",
        help="settings file (TOML, see `nssjax config`) whose [capture] table sets the defaults of these options",
    )
    p.add_argument("-o", "--out", "--output", dest="output", type=Path, required=True, help="output .npz")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no diagnostics (warnings still print)")
    p.set_defaults(func=main)
    return p  # fmt: skip


def _say(msg: str) -> None:
    """A warning or diagnostic on stderr (printed whatever ``--quiet`` says: callers decide)."""
    print(f"nssjax capture: {msg}", file=sys.stderr)


def _settings(args: argparse.Namespace):
    """The capture settings: the ``--config`` file's ``[capture]`` table (else the defaults) with
    the options given on the command line over it."""
    import dataclasses

    from ..settings_file import CaptureSettings, load_settings

    base = load_settings(args.config).capture if args.config is not None else CaptureSettings()
    options = {"voxel_mm": args.voxel_mm, "bounds_frames": args.bounds_frames, "k": args.k,
               "background_frames": args.background_frames, "plate_free_frames": args.plate_free_frames,
               "min_views": args.min_views}  # fmt: skip
    given = {k: v for k, v in options.items() if v is not None}
    if args.method is not None:
        given["silhouettes"] = dataclasses.replace(base.silhouettes, method=args.method)
    try:
        return dataclasses.replace(base, **given)
    except InvalidInputError as exc:
        name, _, rest = str(exc).partition(" ")
        if name in given:  # a command-line option's value
            raise InvalidInputError(f"--{name.replace('_', '-')} {rest}") from None
        raise InvalidInputError(f"{args.config} [capture]: {exc}") from None


def _err(msg: str) -> int:
    print(f"nssjax capture: error: {msg}", file=sys.stderr)
    return 1


def main(args: argparse.Namespace) -> int:
    """Run ``nssjax capture``; returns the exit status (0 ok, 1 an error nssjax explains)."""
    try:
        return _capture(args)
    except NssjaxError as exc:
        return _err(str(exc))


def _fit_rig(rig, sizes: list[tuple[int, int]], scale: float | None):
    """The rig at the videos' image sizes: a few pixels off the calibration is a warning (on
    stderr), a real mismatch an error (:func:`nssjax.capture.rigfiles.fit_rig_to_videos`)."""
    from .rigfiles import fit_rig_to_videos

    fitted, warnings = fit_rig_to_videos(rig, sizes, scale=scale)
    for w in warnings:
        _say(f"warning: {w}")
    return fitted


def _check_paths(args, n: int, names: list[str]) -> None:
    if len(args.videos) != n:
        raise InvalidInputError(
            f"the rig has {n} cameras ({', '.join(names)}) but {len(args.videos)} videos were given"
        )
    for what, paths in (("background videos", args.background), ("mask folders", args.masks)):
        if paths is not None and len(paths) != n:
            raise InvalidInputError(f"the rig has {n} cameras ({', '.join(names)}) but {len(paths)} {what} were given")
    for path in [*args.videos, *(args.background or [])]:
        if not path.exists():
            raise InvalidInputError(f"video {path} does not exist")
    for path in args.masks or []:
        if not path.is_dir():
            raise InvalidInputError(f"mask folder {path} does not exist or is not a folder")


def _spread(wanted: Sequence[int], k: int) -> list[int]:
    """``k`` frames spread evenly over the selection (all when it has fewer)."""
    pos = np.unique(np.linspace(0, len(wanted) - 1, min(k, len(wanted))).round().astype(int))
    return [wanted[i] for i in pos]


def _capture(args: argparse.Namespace) -> int:
    from .._progress import progress
    from ..io.atomic import check_output_path
    from ..io.volumes import CaptureRecord, save_sequence
    from .carving import Carver, VoxelGrid
    from .formats import read_rig
    from .masks import image_files, source_info

    if args.output.suffix != ".npz":
        raise InvalidInputError(f"output {args.output} must end in .npz")
    check_output_path(args.output)
    cs = _settings(args)
    if args.scale is not None and not (np.isfinite(args.scale) and args.scale > 0):
        raise InvalidInputError(f"--scale must be a positive factor, got {args.scale}")
    rig = read_rig(args.rig)
    n = len(rig)
    if cs.min_views is not None and not 1 <= cs.min_views <= n:
        raise InvalidInputError(f"--min-views must be between 1 and the rig's {n} cameras, got {cs.min_views}")
    settings = cs.carve_settings(n)
    _check_paths(args, n, rig.names)
    infos = [source_info(v) for v in args.videos]
    rig = _fit_rig(rig, [i.size for i in infos], args.scale)
    stop = min(i.n_frames for i in infos)
    if args.masks is not None:
        counts = [len(image_files(d, what="mask folder")) for d in args.masks]
        if min(counts) < stop:
            _say("warning: "
                 f"the mask folders hold {min(counts)} images for videos of {stop} frames: frames past "
                 f"{min(counts) - 1} have no mask")  # fmt: skip
            stop = min(counts)
    wanted = range(*args.frames.indices(stop))
    if len(wanted) == 0:
        raise InvalidInputError(f"--frames selects no frame of videos with {stop} frames")
    bounds = None if args.bounds is None else (np.asarray(args.bounds[:3]), np.asarray(args.bounds[3:]))
    if bounds is not None and np.any(bounds[1] <= bounds[0]):
        raise InvalidInputError(f"--bounds: the upper corner must exceed the lower, got {args.bounds}")

    if args.masks is not None:
        stream, masks_at = _from_masks(args.masks, infos)
    elif args.background is not None:
        stream, masks_at = _from_background(args, cs, infos, rig)
    else:
        stream, masks_at = _plate_free(args, cs, rig, wanted, stop, bounds)

    if bounds is None:
        bounds = _auto_bounds(rig, masks_at, _spread(wanted, cs.bounds_frames), quiet=args.quiet)
    grid = VoxelGrid.from_bounds(*bounds, cs.voxel_mm)
    if grid.n_voxels > 200_000_000:
        raise InvalidInputError(f"the grid has {grid.n_voxels:,} voxels; use a larger --voxel-mm or smaller --bounds")
    carver = Carver(rig, grid, settings)
    volumes = []
    batch: list[list[np.ndarray]] = []
    for frame_masks in progress(stream(wanted), total=len(wanted), label="carving", enabled=not args.quiet):
        batch.append(frame_masks)
        if len(batch) == carver.batch:
            volumes += carver.carve([np.stack(c) for c in zip(*batch, strict=True)])
            batch = []
    if batch:
        volumes += carver.carve([np.stack(c) for c in zip(*batch, strict=True)])
    if not volumes:
        raise InvalidInputError("no frame could be read from the videos")
    if len(volumes) < len(wanted):
        _say(f"warning: the videos end after {len(volumes)} of the {len(wanted)} selected frames")
    step = args.frames.step or 1
    fps = args.fps if args.fps is not None else (infos[0].fps / step if infos[0].fps > 0 else None)
    if fps is None:
        _say("warning: the frame rate is unknown (image folders); `nssjax run` will need --fps")
    record = CaptureRecord(
        rig,
        tuple(str(v.resolve()) for v in args.videos),
        np.asarray(wanted[: len(volumes)]),
        None if args.masks is None else tuple(str(d.resolve()) for d in args.masks),
    )
    save_sequence(args.output, volumes, fps=fps, capture=record)
    occ = [v.n_occupied for v in volumes]
    empty = sum(1 for o in occ if o == 0)
    if empty:
        _say(f"warning: {empty} of {len(occ)} frames carved no voxel: check the silhouettes, the bounds and -k")
    print(f"wrote {args.output}: {len(volumes)} frames of {grid.shape} voxels at {cs.voxel_mm:g} mm, "
          f"occupied {min(occ)}..{max(occ)}")  # fmt: skip
    return 0


MaskStream = Callable[[Sequence[int]], Iterator[list[np.ndarray]]]
MasksAt = Callable[[Sequence[int]], list[np.ndarray]]


def _from_masks(folders: list[Path], infos) -> tuple[MaskStream, MasksAt]:
    """Silhouettes read from one mask folder per camera."""
    from .masks import image_files, read_mask

    files = [image_files(d, what="mask folder") for d in folders]
    sizes = [i.size for i in infos]
    for f, s in zip(files, sizes, strict=True):
        read_mask(f[0], size=s)  # a mask of the wrong size is an error before any work

    def masks_at(idx):
        return [np.stack([read_mask(f[i], size=s) for i in idx]) for f, s in zip(files, sizes, strict=True)]

    def stream(wanted):
        for i in wanted:
            yield [read_mask(f[i], size=s) for f, s in zip(files, sizes, strict=True)]

    return stream, masks_at


def _from_background(args, cs, infos, rig) -> tuple[MaskStream, MasksAt]:
    """Silhouettes from one empty-scene video per camera and a background model."""
    from .masks import iter_source_frames, source_info
    from .silhouettes import BackgroundModel

    sil = cs.silhouettes
    models = []
    for bg, info, cam in zip(args.background, infos, rig, strict=True):
        bg_info = source_info(bg)
        if tuple(bg_info.size) != tuple(info.size):
            raise InvalidInputError(
                f"background {bg} is {bg_info.size[0]}x{bg_info.size[1]} but camera {cam.name}'s video is "
                f"{info.size[0]}x{info.size[1]}"
            )
        # the container's count can exceed the decodable frames: stay a few frames short
        last = max(bg_info.n_frames - 3, 1)
        idx = np.unique(np.linspace(0, last - 1, min(cs.background_frames, last)).astype(int))
        models.append(BackgroundModel.fit((f for _, f in iter_source_frames(bg, idx)), sil))

    def masks_at(idx):
        return [
            np.stack([m.mask(f) for _, f in iter_source_frames(v, idx)])
            for m, v in zip(models, args.videos, strict=True)
        ]

    def stream(wanted):
        readers = [iter_source_frames(v, wanted) for v in args.videos]
        for frames in zip(*readers, strict=False):
            yield [m.mask(f) for m, (_, f) in zip(models, frames, strict=True)]

    return stream, masks_at


def _plate_free(args, cs, rig, wanted, stop: int, bounds) -> tuple[MaskStream, MasksAt]:
    """Silhouettes without an empty-scene video: the plate-free method on the selected frames and
    ``--plate-free-frames`` more spread over the video (a pixel's background is learnt from the
    frames where the subject is elsewhere: a few frames close together cannot teach it)."""
    try:
        from .plate_free import plate_free_masks
    except ImportError:
        raise InvalidInputError(
            "without --masks or --background the silhouettes come from the plate-free method "
            "(nssjax.capture.plate_free), which this installation lacks: pass --masks or --background"
        ) from None
    from .masks import iter_source_frames

    extra = np.linspace(0, stop - 1, min(cs.plate_free_frames, stop)).round().astype(int)
    used = sorted(set(wanted) | set(extra.tolist()))
    frames = [np.stack([f for _, f in iter_source_frames(v, used)]) for v in args.videos]
    t = min(len(f) for f in frames)
    frames = [f[:t] for f in frames]
    if not args.quiet:
        _say(f"plate-free silhouettes: {t} frames x {len(frames)} cameras ({len(wanted)} selected)")
    masks = plate_free_masks(rig, frames, bounds=bounds, settings=cs.plate_free)
    where = {w: i for i, w in enumerate(used[:t])}

    def masks_at(idx):
        return [m[[where[i] for i in idx]] for m in masks]

    def stream(wanted):
        for i in wanted:
            if i not in where:
                return
            yield [m[where[i]] for m in masks]

    return stream, masks_at


def _auto_bounds(rig, masks_at: MasksAt, frames: list[int], *, quiet: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Bounds from the silhouettes of ``frames``, rounded out to whole mm and printed for reuse."""
    from .bounds import auto_bounds

    lo, hi = auto_bounds(rig, masks_at(frames))
    lo, hi = np.floor(lo), np.ceil(hi)
    text = " ".join(f"{v:.0f}" for v in (*lo, *hi))
    if not quiet:
        _say(f"bounds found from the silhouettes of frames {', '.join(map(str, frames))} "
         f"({(hi - lo).round().astype(int).tolist()} mm); to reuse them: --bounds {text}")  # fmt: skip
    return lo, hi
