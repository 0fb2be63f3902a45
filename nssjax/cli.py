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
    src.add_argument(
        "--motion", choices=sorted(PROCEDURAL_MOTIONS), default="waving",
        help="procedural motion to synthesize (default waving)",
    )  # fmt: skip
    src.add_argument("--bvh", type=Path, help="a BVH clip to put the body on (resampled to --fps)")
    p.add_argument("--voxel-mm", type=float, default=50.0, help="voxel edge in mm (paper: 50)")
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: the motion's)")
    p.add_argument("--fps", type=float, default=10.0, help="capture rate in Hz (paper: 10)")
    p.add_argument("--height-mm", type=float, default=1750.0, help="body height in mm")
    p.add_argument("--artifacts", action="store_true", help="add ghost/shadow voxels and dropout")
    p.add_argument("--seed", type=int, default=0, help="seed of the artifacts' random draws (default 0)")
    p.add_argument("-o", "--out", type=Path, default=Path("nssjax-out"), help="output folder (created)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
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
        for J in progress(motion.joints, label=f"synth {motion.name}", enabled=not args.quiet)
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
    """Frames of a volume file, a sequence file or a folder of frame files, and the stored fps
    (:func:`nssjax.runner.load_frames`)."""
    from .runner import load_frames

    return load_frames(path, voxel_mm)


def _run_parser(sub) -> None:
    from .io.outputs import OUTPUT_FORMATS
    from .refine.config import SOLVERS

    formats = "; ".join(f"{ext} {what}" for ext, what in OUTPUT_FORMATS.items())
    p = sub.add_parser(
        "run",
        help="volumes to motion: NSS skeleton curves, the sequence pass; BVH, TRC, CSV, NPZ, C3D, PLY and a run report",
        description=(
            "Run nssjax on a volume file (.npz/.npy), a sequence file (T x X x Y x Z .npz, e.g. from `nssjax synth` "
            "or `nssjax capture`) or a folder of frame files (natural order: frame1, frame2, frame10), and write the "
            "motion (-o once per file; the format from the extension) and a run report (report.json beside the "
            "first output: every frame's status and fill, the settings, versions, device and timings). Prints a "
            "per-frame summary: which frames had their own posture and why the others were filled. "
            f"Formats: {formats}."
        ),
    )
    p.add_argument("input", type=Path, help="volume file, sequence file or folder of frame files")
    p.add_argument(
        "-o", "--out", "--output", dest="output", type=Path, action="append", required=True, metavar="FILE",
        help="output file, the format from its extension: .bvh, .trc, .csv, .npz, .c3d, .ply (a .ply holds the "
        "joints and bones of every frame in one file); may be given more than once",
    )  # fmt: skip
    p.add_argument("--fps", type=float, default=None, help="capture rate in Hz (default: the file's, else 10)")
    p.add_argument("--voxel-mm", type=float, default=None, help="voxel edge in mm for files that store none (.npy)")
    p.add_argument(
        "--channel-order", default="ZXY", metavar="ORDER",
        help="Euler order of the BVH rotation channels and of the CSV joint angles, e.g. ZXY (default), XYZ",
    )  # fmt: skip
    p.add_argument(
        "--units", choices=["mm", "cm", "m"], default=None,
        help="length unit of the files (default: TRC m, every other format mm; the .npz is always mm)",
    )  # fmt: skip
    p.add_argument(
        "--up", choices=["z", "y"], default="z",
        help="up axis of the files' world (volumes are Z up); y: BVH and CSV (X, Z, -Y), TRC, C3D and PLY as "
        "Pose2Sim (Y, Z, X); the .npz stays Z up",
    )  # fmt: skip
    p.add_argument(
        "--cutoff-hz", type=float, default=None, metavar="HZ",
        help="low-pass cutoff of the joint angles and root (default min(6, 0.3 fps); 0: off)",
    )  # fmt: skip
    p.add_argument("--figures", type=Path, default=None, metavar="DIR",
                   help="also write the paper's figures and an animation into DIR")  # fmt: skip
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
        "--refine", default=None, choices=list(SOLVERS), metavar="SOLVER",
        help=f"polish every frame's pose by fitting the model to its voxels with SOLVER: {', '.join(SOLVERS)} "
        "(lm is Levenberg-Marquardt, the usual choice)",
    )  # fmt: skip
    p.add_argument(
        "--report", type=Path, default=None, metavar="FILE",
        help="write the run report (JSON) here (default: report.json in the first output's folder)",
    )  # fmt: skip
    p.add_argument(
        "--config", type=Path, default=None, metavar="FILE.toml",
        help="settings file ([pipeline] with [pipeline.sequence], [pipeline.refine]; `nssjax config` prints the "
        "defaults); command-line options override it",
    )  # fmt: skip
    p.add_argument(
        "--subjects", type=_subjects_arg, default=1, metavar="N",
        help="several people: track every body of at least 0.015 m^3 (N largest, or 'all') and write each "
        "subject's outputs as <stem>_s0.bvh, <stem>_s1.bvh, ...; the report lists them (default 1: the largest body)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_main)


def _subjects_arg(text: str):
    """``--subjects``: ``all`` or a positive number."""
    import argparse

    if text == "all":
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be 'all' or a positive number of subjects, got {text!r}")
    return n


def _run_options(args):
    """``nssjax run``'s arguments (and a ``--config`` settings file, command-line options over it)
    as ``RunOptions``."""
    from .runner import RunOptions, config_and_refine

    config, refine = config_and_refine(getattr(args, "config", None), args.refine)
    return RunOptions(
        fps=args.fps, voxel_mm=args.voxel_mm, cutoff_hz=args.cutoff_hz, refine=refine, units=args.units,
        up=args.up, channel_order=args.channel_order, ghosts=not args.no_ghosts, overlay=args.overlay,
        figures=args.figures, report=args.report, config=config,
        subjects=getattr(args, "subjects", 1),
    )  # fmt: skip


def _run_main(args) -> int:
    from .runner import run_file

    options = _run_options(args)
    report = run_file(
        args.input, args.output, options, progress=not args.quiet,
        say=lambda line: print(f"nssjax run: {line}", file=sys.stderr),
    )  # fmt: skip
    for frame in report["frames"]:
        if frame["fill"] != "measured":
            print(f"  frame {frame['index']:4d}: {frame['fill']:12s} {frame['reason']}")
    for sub in report.get("subjects", ()):
        joined = f", joined in frames {sub['joined_frames']}" if sub["joined_frames"] else ""
        print(f"  subject {sub['subject']}: {sub['summary']} ({sub['n_frames']} frames{joined})")
    print(f"{args.input}: {report['summary']}")
    refine_s = report["timings"]["sequence_pass"].get("refine")
    if refine_s is not None:
        print(f"refined with {report['settings']['run']['refine_solver']} in {refine_s:.1f} s")
    written = [o["path"] for o in report["outputs"]] if "subjects" in report else list(map(str, args.output))
    print(f"wrote {', '.join(written)} and the run report {options.report_path(args.output)}")
    if options.figures is not None:
        print(f"wrote {len(report['figures'])} figures to {options.figures}")
    if options.overlay is not None:
        print(f"wrote {len(report['overlays'])} overlay files to {options.overlay}")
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
    p.add_argument("-o", "--out", type=Path, default=Path("nssjax-demo"), help="output folder (created)")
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


def _config_parser(sub) -> None:
    p = sub.add_parser(
        "config",
        help="print the default settings as a TOML file, with a comment per setting",
        description=(
            "Print every setting of nssjax (the pipeline's, NSS's, the sequence pass's, the refinement's, "
            "capture's and simulate's) with its default and a comment, as a TOML file that --config reads. "
            "Keep the keys you change; the others keep their defaults."
        ),
    )
    p.add_argument(
        "-o", "--out", type=Path, default=None, metavar="FILE",
        help="write the file here (never over an existing one) instead of printing it",
    )  # fmt: skip
    p.add_argument(
        "--check", type=Path, default=None, metavar="FILE",
        help="read a settings file and report whether it is valid (exit 1 with the problem if not)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="print nothing but the settings")
    p.set_defaults(func=_config_main)


def _config_main(args) -> int:
    from .io.atomic import atomic_open, check_output_path
    from .settings_file import dump_defaults, load_settings

    if args.check is not None:
        load_settings(args.check)
        if not args.quiet:
            print(f"{args.check}: valid nssjax settings")
        return 0
    text = dump_defaults()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if args.out.exists():
        raise NssjaxError(f"--out {args.out} exists; settings files are never overwritten: remove it or pick a name")
    with atomic_open(check_output_path(args.out), "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    if not args.quiet:
        print(f"wrote {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="nssjax", description="Model-free markerless motion capture with nonlinear spherical shells."
    )
    parser.add_argument("--version", action="version", version=f"nssjax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from .batch.cli import add_parser as add_batch_parser
    from .capture.calibrate_cli import add_parser as add_calibrate_parser
    from .capture.cli import add_parser as add_capture_parser
    from .sim.cli import add_parser as add_simulate_parser

    _synth_parser(sub)
    _run_parser(sub)
    _demo_parser(sub)
    add_capture_parser(sub)
    add_simulate_parser(sub)
    add_batch_parser(sub)
    add_calibrate_parser(sub)
    _config_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status: 0 done, 1 a failure nssjax explains (on
    stderr), 2 a usage error (argparse's message), 130 interrupted (Ctrl-C)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage errors (2), --help and --version (0)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    from ._startup import interrupted_at_start
    from .cache import enable_compilation_cache
    from .io.atomic import interrupt_guard

    enable_compilation_cache(enabled=not getattr(args, "no_cache", False))  # --no-cache, NSSJAX_CACHE=0: off
    try:
        with interrupt_guard():  # a Ctrl-C that lands where Python ignores it still stops the run before any write
            if interrupted_at_start():  # Ctrl-C while JAX was imported: nothing has been done yet
                raise KeyboardInterrupt
            return int(args.func(args) or 0)
    except NssjaxError as exc:
        print(f"nssjax {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # a file the system refuses (permissions, a full disk): said, not a traceback
        print(f"nssjax {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"nssjax {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
