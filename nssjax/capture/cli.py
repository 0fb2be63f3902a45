"""``nssjax capture RIG VIDEOS... --background BGS... --bounds ... -o volumes.npz``.

Reads a rig (a rig file or a folder of per-camera folders with config.xml), one video per
camera in the rig's order and one empty-scene video per camera, fits a background model per
camera, carves every selected frame on the grid of ``--bounds`` at ``--voxel-mm`` and writes
the sequence with :func:`nssjax.io.save_sequence`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import NssjaxError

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
            "Background subtraction and look-up-table voxel carving of every frame: a voxel is "
            "occupied when at least K of the cameras that see it (default: all) put it inside "
            "their silhouette. Writes a (T, X, Y, Z) volume sequence .npz for `nssjax run`."
        ),
    )
    p.add_argument("rig", type=Path, help="rig file (.yml/.xml) or folder of camN/config.xml")
    p.add_argument("videos", type=Path, nargs="+", help="one video per camera, in the rig's order")
    p.add_argument(
        "--background", type=Path, nargs="+", required=True, help="one empty-scene video per camera"
    )
    p.add_argument(
        "--bounds", type=float, nargs=6, required=True, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
        help="capture volume in world mm (lower and upper corner)",
    )
    p.add_argument("--voxel-mm", type=float, default=50.0, help="voxel edge in mm (paper: 50)")
    p.add_argument("-k", type=int, default=None, help="silhouettes that must agree (default: all that see)")
    p.add_argument("--min-views", type=int, default=2, help="cameras that must see a voxel")
    p.add_argument("--frames", type=_slice, default=slice(None), help="START:STOP[:STEP] of the videos")
    p.add_argument("--background-frames", type=int, default=25, help="empty-scene frames to model")
    p.add_argument("--method", choices=("median", "mog2", "knn"), default="median")
    p.add_argument("--fps", type=float, default=None, help="frame rate stored (default: the video's / step)")
    p.add_argument("-o", "--output", type=Path, required=True, help="output .npz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)
    return p


def _err(msg: str) -> int:
    print(f"nssjax capture: error: {msg}", file=sys.stderr)
    return 2


def main(args: argparse.Namespace) -> int:
    """Run ``nssjax capture``; returns the exit status (0 ok, 2 bad input, 1 failure)."""
    from .._progress import progress
    from ..io import save_sequence
    from ..io.atomic import check_output_path
    from .carving import Carver, CarveSettings, VoxelGrid
    from .formats import read_rig
    from .silhouettes import BackgroundModel, SilhouetteSettings
    from .video import iter_frames, video_info

    try:
        if args.output.suffix != ".npz":
            return _err(f"output {args.output} must end in .npz")
        check_output_path(args.output)
        rig = read_rig(args.rig)
        n = len(rig)
        if len(args.videos) != n:
            return _err(f"the rig has {n} cameras ({', '.join(rig.names)}) but {len(args.videos)} videos were given")
        if len(args.background) != n:
            return _err(f"the rig has {n} cameras but {len(args.background)} background videos were given")
        for path in [*args.videos, *args.background]:
            if not path.is_file():
                return _err(f"video {path} does not exist")
        if not (np.isfinite(args.voxel_mm) and args.voxel_mm > 0):
            return _err(f"--voxel-mm must be a positive number of mm, got {args.voxel_mm}")
        if args.background_frames < 1:
            return _err("--background-frames must be at least 1")
        infos = [video_info(v) for v in args.videos]
        sizes = []
        for cam, info, v in zip(rig, infos, args.videos, strict=True):
            if cam.image_size is not None and tuple(cam.image_size) != tuple(info.size):
                return _err(f"{v} is {info.size[0]}x{info.size[1]} but camera {cam.name} is calibrated for "
                            f"{cam.image_size[0]}x{cam.image_size[1]}")
            sizes.append(info.size)
        rig = rig.with_image_sizes(sizes)
        lo, hi = np.asarray(args.bounds[:3]), np.asarray(args.bounds[3:])
        grid = VoxelGrid.from_bounds(lo, hi, args.voxel_mm)
        if grid.n_voxels > 200_000_000:
            return _err(f"the grid has {grid.n_voxels:,} voxels; use a larger --voxel-mm or smaller --bounds")
        settings = CarveSettings(k=args.k, min_views=args.min_views)
        sil = SilhouetteSettings(method=args.method)
        models = []
        for bg in args.background:
            nb = video_info(bg).n_frames
            # the container's count can exceed the decodable frames: stay a few frames short
            last = max(nb - 3, 1)
            idx = np.unique(np.linspace(0, last - 1, min(args.background_frames, last)).astype(int))
            models.append(BackgroundModel.fit((f for _, f in iter_frames(bg, idx)), sil))
        carver = Carver(rig, grid, settings)
        stop = min(i.n_frames for i in infos)
        wanted = range(*args.frames.indices(stop))
        if len(wanted) == 0:
            return _err(f"--frames selects no frame of videos with {stop} frames")
        readers = [iter_frames(v, wanted) for v in args.videos]
        volumes = []
        batch: list[list[np.ndarray]] = []
        for frames in progress(zip(*readers, strict=False), total=len(wanted), label="carving",
                               enabled=not args.quiet):
            batch.append([m.mask(f) for m, (_, f) in zip(models, frames, strict=True)])
            if len(batch) == carver.batch:
                volumes += carver.carve([np.stack(c) for c in zip(*batch, strict=True)])
                batch = []
        if batch:
            volumes += carver.carve([np.stack(c) for c in zip(*batch, strict=True)])
        if not volumes:
            return _err("no frame could be read from the videos")
        if len(volumes) < len(wanted):
            print(f"nssjax capture: warning: the videos end after {len(volumes)} of the "
                  f"{len(wanted)} selected frames", file=sys.stderr)
        step = args.frames.step or 1
        fps = args.fps if args.fps is not None else (infos[0].fps / step if infos[0].fps > 0 else None)
        save_sequence(args.output, volumes, fps=fps)
        occ = [v.n_occupied for v in volumes]
        print(f"wrote {args.output}: {len(volumes)} frames of {grid.shape} voxels at {args.voxel_mm:g} mm, "
              f"occupied {min(occ)}..{max(occ)}", file=sys.stderr)
        return 0
    except NssjaxError as exc:
        return _err(str(exc))
