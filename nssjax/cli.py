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
    if not (np.isfinite(args.height_mm) and 300.0 <= args.height_mm <= 3000.0):
        raise NssjaxError(f"--height-mm must be a body height in mm (300 to 3000), got {args.height_mm}")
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


def _load_frames(path: Path, voxel_mm: float | None):
    """Frames of a volume file, a sequence file or a folder of frame files, and the stored fps."""
    from .capture.masks import natural_key
    from .errors import DataNotFoundError
    from .io import load_sequence, sequence_fps

    vs = None if voxel_mm is None else float(voxel_mm)
    if path.is_dir():
        files = sorted(
            (p for p in path.iterdir() if p.suffix in (".npz", ".npy") and not p.name.startswith(".")),
            key=lambda p: natural_key(p.name),
        )  # frame1, frame2, frame10
        if not files:
            raise DataNotFoundError(f"{path} holds no .npz or .npy volume files")
        vols = [v for f in files for v in load_sequence(f, voxel_size=vs)]
        return vols, None  # mixed voxel sizes: run_sequence warns
    if not path.exists():
        raise DataNotFoundError(f"input {path} does not exist")
    return load_sequence(path, voxel_size=vs), sequence_fps(path)


OUTPUT_FORMATS = {".bvh": "BVH motion (rotations of the normalized model)", ".trc": "TRC markers (Pose2Sim names)"}


def _run_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="volumes to motion: NSS skeleton curves, the sequence pass, BVH and TRC files",
        description=(
            "Run nssjax on a volume file (.npz/.npy), a sequence file (T x X x Y x Z .npz, e.g. from `nssjax synth` "
            "or `nssjax capture`) or a folder of frame files (sorted by name), and write the motion as BVH and/or "
            "TRC (-o once per file; the format from the extension). Prints a per-frame summary: which frames had "
            "their own posture and why the others were filled."
        ),
    )
    p.add_argument("input", type=Path, help="volume file, sequence file or folder of frames")
    p.add_argument(
        "-o", "--output", type=Path, action="append", required=True, metavar="FILE",
        help="output file, .bvh (rotations) or .trc (Pose2Sim-named joint markers); may be given more than once",
    )  # fmt: skip
    p.add_argument("--fps", type=float, default=None, help="capture rate in Hz (default: the file's, else 10)")
    p.add_argument("--voxel-mm", type=float, default=None, help="voxel edge in mm for files that store none (.npy)")
    p.add_argument("--channel-order", default="ZXY", help="BVH rotation channel order (default ZXY)")
    p.add_argument(
        "--units", choices=["mm", "cm", "m"], default=None, help="length unit of the files (default: BVH mm, TRC m)"
    )
    p.add_argument(
        "--up", choices=["z", "y"], default="z",
        help="up axis of the files' world (volumes are Z up); y: BVH (X, Z, -Y), TRC as Pose2Sim (Y, Z, X)",
    )  # fmt: skip
    p.add_argument("--cutoff-hz", type=float, default=None, help="low-pass cutoff (default min(6, 0.3 fps); 0: off)")
    p.add_argument("--figures", type=Path, default=None, help="also write the paper's figures and an animation here")
    p.add_argument(
        "--overlay", type=Path, default=None, metavar="DIR",
        help="draw the skeleton over each camera's frames (a PNG sheet and an MP4 per camera) into DIR; "
        "needs a sequence written by `nssjax capture`",
    )  # fmt: skip
    p.add_argument(
        "--no-ghosts", action="store_true",
        help="keep limbs no camera confirms (default: a sequence from `nssjax capture` drops ghost limbs of the hull)",
    )  # fmt: skip
    p.add_argument(
        "--refine", nargs="?", const="lm", default=None, choices=["lm", "gauss_newton", "dogleg", "lbfgsb"],
        help="polish every frame's pose by fitting the model to its voxels (solver; default lm)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_main)


def _check_outputs(outputs: list[Path]) -> list[Path]:
    """Every output has a known extension, names a distinct file, and its folder is writable."""
    from .io.atomic import check_output_path

    known = " or ".join(OUTPUT_FORMATS)
    for out in outputs:
        if out.suffix.lower() not in OUTPUT_FORMATS:
            raise NssjaxError(f"--output {out}: unknown format {out.suffix or '(no extension)'!r}; name a {known} file")
    resolved = [o.resolve() for o in outputs]
    if len(set(resolved)) != len(resolved):
        raise NssjaxError(f"--output names the same file twice: {[str(o) for o in outputs]}")
    return [check_output_path(o) for o in outputs]


def _capture_record(path: Path):
    """The capture record of a sequence file (``nssjax capture`` writes one), else None."""
    from .io.volumes import load_capture

    if path.is_dir() or path.suffix != ".npz" or not path.exists():
        return None
    return load_capture(path)


def _check_run_options(args) -> None:
    """What ``nssjax run`` would otherwise find wrong only after all the work: the BVH channel order,
    a figures folder that is a file, output names the file system refuses."""
    import os

    from .kinematics.rotations import _order

    if any(o.suffix.lower() == ".bvh" for o in args.output):
        try:
            _order(args.channel_order)
        except NssjaxError as exc:
            raise NssjaxError(f"--channel-order {args.channel_order!r}: {exc}") from exc
    if args.figures is not None and args.figures.exists() and not args.figures.is_dir():
        raise NssjaxError(f"--figures {args.figures} is a file; give a folder (it is created)")
    if args.overlay is not None and args.overlay.exists() and not args.overlay.is_dir():
        raise NssjaxError(f"--overlay {args.overlay} is a file; give a folder (it is created)")
    for out in args.output:
        limit = os.pathconf(out.parent if str(out.parent) else ".", "PC_NAME_MAX")
        if len(os.fsencode(out.name)) + 24 > limit:  # the atomic write's temporary name is longer
            raise NssjaxError(f"--output {out.name[:40]}...: the name is too long for the file system ({limit} bytes)")


def _check_overlay(args, capture):
    """The capture record (with its videos present) and the overlay folder, before any work."""
    from .errors import InvalidInputError

    if capture is None:
        raise InvalidInputError(
            f"--overlay: {args.input} has no capture record (the rig and videos it was carved from); "
            "only sequences written by `nssjax capture` have one"
        )
    for v in [*capture.videos, *(capture.masks or ())]:
        if not Path(v).exists():
            raise InvalidInputError(f"--overlay: {v}, recorded in {args.input}, does not exist (moved?)")
    if args.overlay.exists() and not args.overlay.is_dir():
        raise InvalidInputError(f"--overlay {args.overlay} is a file; name a folder")
    args.overlay.mkdir(parents=True, exist_ok=True)
    return capture


def _run_main(args) -> int:
    import warnings

    from .io.trc import write_trc
    from .sequence import Fill, SequenceConfig, run_sequence

    outputs = _check_outputs(args.output)
    _check_run_options(args)
    capture = _capture_record(args.input)
    if args.overlay is not None:
        _check_overlay(args, capture)
    vols, stored_fps = _load_frames(args.input, args.voxel_mm)
    fps = args.fps if args.fps is not None else (stored_fps or 10.0)
    if args.fps is None and stored_fps is None:
        print("nssjax run: the input stores no frame rate; using 10 Hz (pass --fps)", file=sys.stderr)
    refine = None
    if args.refine is not None:
        from .refine import RefineConfig

        refine = RefineConfig(solver=args.refine)
    cameras = None
    if capture is not None and not args.no_ghosts:
        cameras = capture.rig
        print(f"nssjax run: ghost limbs tested against the {len(cameras)} cameras of the capture record",
              file=sys.stderr)  # fmt: skip
    motion = run_sequence(
        vols, fps=fps, sequence=SequenceConfig(cutoff_hz=args.cutoff_hz), progress=not args.quiet, refine=refine,
        cameras=cameras,
    )  # fmt: skip
    written = []
    for out in outputs:
        if out.suffix.lower() == ".bvh":
            units = args.units or "mm"
            written.append(motion.to_bvh(out, channel_order=args.channel_order, units=units, up=args.up))
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                written.append(write_trc(out, motion, units=args.units or "m", up=args.up))
            for w in caught:
                print(f"nssjax run: warning: {w.message}", file=sys.stderr)
    for t, (f, why) in enumerate(zip(motion.fill, motion.reasons, strict=True)):
        if f is not Fill.MEASURED:
            print(f"  frame {t:4d}: {f.name.lower():12s} {why}")
    for w in motion.warnings:
        print(f"nssjax run: warning: {w}", file=sys.stderr)
    print(f"{args.input}: {motion.summary()}")
    if "refine" in motion.timings:
        print(f"refined with {args.refine} in {motion.timings['refine']:.1f} s")
    print(f"wrote {', '.join(map(str, written))}")
    if args.figures is not None:
        from .demo import write_motion_figures

        figs = write_motion_figures(motion, args.figures, outputs[0].stem)
        print(f"wrote {len(figs)} figures to {args.figures}")
    if args.overlay is not None:
        from .viz.overlay import draw_overlays

        files = draw_overlays(motion, capture, args.overlay)
        print(f"wrote {len(files)} overlay files to {args.overlay}")
    return 0


def _demo_parser(sub) -> None:
    from .demo import DEMO_MOTIONS

    p = sub.add_parser(
        "demo",
        help="the paper's three motions on the built-in body: synthesize, capture, BVH, figures, accuracy",
        description=(
            "Synthesize waving, walking and jumping jacks on the built-in body, voxelize them, run the whole "
            "pipeline (NSS per frame, the sequence pass), write BVH files, the paper's figures and animations "
            "into --out, and print the accuracy against the ground truth the synthesis knows."
        ),
    )
    p.add_argument("--out", type=Path, default=Path("nssjax-demo"), help="output folder (created)")
    p.add_argument("--voxel-mm", type=float, default=25.0, help="voxel edge in mm (default 25; the paper used 50)")
    p.add_argument("--frames", type=int, default=60, help="frames per motion (at 10 Hz)")
    p.add_argument("--motions", nargs="+", default=list(DEMO_MOTIONS), help="procedural motions to run")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and animations")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo_main)


def _demo_main(args) -> int:
    from .demo import run_demo

    clips = run_demo(
        args.out, voxel_mm=args.voxel_mm, n_frames=args.frames, motions=args.motions,
        figures=not args.no_figures, progress=not args.quiet,
    )  # fmt: skip
    print(f"nssjax demo at {args.voxel_mm:g} mm voxels, 10 Hz; accuracy against the synthetic ground truth:")
    for c in clips:
        print("  " + c.line())
    n_figs = sum(len(c.figures) for c in clips)
    print(f"wrote {', '.join(str(c.bvh) for c in clips)}" + (f" and {n_figs} figures in {args.out / 'figures'}"
                                                          if n_figs else ""))  # fmt: skip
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
    _run_parser(sub)
    _demo_parser(sub)
    add_capture_parser(sub)
    add_simulate_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    from .cache import enable_compilation_cache

    enable_compilation_cache(enabled=not getattr(args, "no_cache", False))  # --no-cache, NSSJAX_CACHE=0: off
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
