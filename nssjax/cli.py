"""The ``nssjax`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import NssjaxError

__all__ = ["main"]


def _synth_parser(sub) -> None:
    from .synth import PROCEDURAL_MOTIONS

    p = sub.add_parser(
        "synth",
        help="synthesize a motion's voxel volume sequence with ground truth, and a picture of it",
        description=(
            "Voxelize a procedural motion (the paper's waving, walking, jumping jacks, or standing) or a "
            "BVH clip on the built-in capsule body. Writes NAME_volumes.npz (T x X x Y x Z), "
            "NAME_groundtruth.npz (joints, labels, separability) and NAME.png into --out."
        ),
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--motion", choices=sorted(PROCEDURAL_MOTIONS), default="waving")
    src.add_argument("--bvh", type=Path, help="a BVH clip to put the body on (resampled to --fps)")
    p.add_argument("--voxel-mm", type=float, default=50.0, help="voxel edge in mm (paper: 50)")
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: the motion's)")
    p.add_argument("--fps", type=float, default=10.0, help="capture rate in Hz (paper: 10)")
    p.add_argument("--height-mm", type=float, default=1750.0, help="body height in mm")
    p.add_argument("--artifacts", action="store_true", help="add ghost/shadow voxels and dropout")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("nssjax-out"), help="output folder (created)")
    p.set_defaults(func=_synth_main)


def _synth_main(args) -> int:
    from . import synth as S
    from ._progress import progress
    from .io import save_sequence
    from .io.atomic import atomic_path
    from .synth.bvh_body import bvh_motion
    from .viz.volumes import plot_volumes

    if not (np.isfinite(args.voxel_mm) and args.voxel_mm > 0):
        raise NssjaxError(f"--voxel-mm must be a positive number of mm, got {args.voxel_mm}")
    if args.frames is not None and args.frames < 1:
        raise NssjaxError(f"--frames must be at least 1, got {args.frames}")
    prop = S.Proportions(height_mm=args.height_mm)
    if args.bvh is not None:
        motion = bvh_motion(args.bvh, fps=args.fps, max_frames=args.frames, stature_mm=args.height_mm)
    else:
        make = S.PROCEDURAL_MOTIONS[args.motion]
        n = args.frames if args.frames is not None else (1 if args.motion == "standing" else 60)
        motion = make(n_frames=n, fps=args.fps, prop=prop)
    args.out.mkdir(parents=True, exist_ok=True)
    artifacts = S.ArtifactModel() if args.artifacts else None
    # voxelize frame by frame on one grid that holds the whole motion, with a progress bar
    bounds = np.stack([S.body_capsules(J, motion.proportions).bounds() for J in motion.joints])
    grid = S.grid_for_bounds(np.stack([bounds[:, 0].min(0), bounds[:, 1].max(0)]), args.voxel_mm)
    rng = np.random.default_rng(args.seed)
    frames = [
        S.synthesize_frame(J, args.voxel_mm, prop=motion.proportions, grid=grid, artifacts=artifacts, rng=rng)
        for J in progress(motion.joints, label=f"synth {motion.name}")
    ]
    name = motion.name
    vol_path = save_sequence(args.out / f"{name}_volumes.npz", [f.volume for f in frames], fps=motion.fps)
    with atomic_path(args.out / f"{name}_groundtruth.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                joints=np.stack([f.joints for f in frames]),
                joint_names=np.array(S.JOINTS),
                labels=np.stack([f.labels for f in frames]),
                part_names=np.array(S.PARTS),
                separable=np.array([f.separable for f in frames]),
                fps=np.float64(motion.fps),
            )
    show = np.unique(np.linspace(0, len(frames) - 1, min(4, len(frames))).round().astype(int))
    png = plot_volumes(
        args.out / f"{name}.png",
        [frames[i].volume for i in show],
        labels=[frames[i].labels for i in show],
        joints=[frames[i].joints for i in show],
        titles=[f"frame {i}" for i in show],
        suptitle=f"{name}: {len(frames)} frames at {motion.fps:g} Hz, {args.voxel_mm:g} mm voxels",
    )
    sep = np.mean([f.separable for f in frames])
    occ = [f.volume.n_occupied for f in frames]
    print(f"{name}: {len(frames)} frames, grid {frames[0].volume.shape}, {min(occ)}-{max(occ)} voxels/frame, "
          f"{100 * sep:.0f}% separable")
    print(f"wrote {vol_path}, {args.out / (name + '_groundtruth.npz')}, {png}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="nssjax", description="Model-free markerless motion capture with nonlinear spherical shells."
    )
    parser.add_argument("--version", action="version", version=f"nssjax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from .capture.cli import add_parser as add_capture_parser
    from .sim.cli import add_parser as add_simulate_parser

    _synth_parser(sub)
    add_capture_parser(sub)
    add_simulate_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except NssjaxError as exc:
        print(f"nssjax {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("nssjax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
