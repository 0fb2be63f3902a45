"""The command line ``nssjax batch INPUT... --out-dir DIR``: its parser, its options as a
:class:`nssjax.runner.RunOptions` and :func:`main`, which runs :func:`nssjax.batch.cluster.run_many` and prints
the summary table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..runner import RunOptions, config_and_refine
from .cluster import run_many
from .items import DEFAULT_FORMATS, REPORT_NAME, CaptureOptions

__all__ = ["add_parser", "main"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``batch`` sub-command on an ``argparse`` sub-parsers object."""
    from ..refine.config import SOLVERS

    p = subparsers.add_parser(
        "batch",
        help="many sequences at once on Dask: one folder of BVH, TRC and run report per input",
        description=(
            "Run `nssjax run` on every INPUT (a volume or sequence file, a folder of frame files, or a recording "
            "folder: a calibration file and one video per camera, carved first as `nssjax capture` does) into "
            "DIR/<item>/ (<item>.bvh, <item>.trc, report.json). The items run as Dask tasks: on a local cluster of "
            "single-threaded worker processes pinned to their cores (--jobs), or on an existing cluster "
            "(--scheduler). Items finished before (a complete report) are skipped, so a stopped batch can be run "
            "again; a failing item records its error in its report.json and the others go on. Exit status: 0 all "
            "done, 1 some item failed (listed) or an error nssjax explains."
        ),
    )
    p.add_argument(
        "inputs", type=Path, nargs="+", metavar="INPUT", help="volume file, frame folder or recording folder"
    )
    p.add_argument(
        "-o", "--out", "--out-dir", dest="out_dir", type=Path, required=True, metavar="DIR",
        help="output folder, one sub-folder per item",
    )  # fmt: skip
    p.add_argument(
        "--jobs", "-j", type=int, default=None, metavar="N", help="local worker processes (default: one per core)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://host:8786 (its workers need nssjax)",
    )
    p.add_argument(
        "--formats",
        nargs="+",
        default=list(DEFAULT_FORMATS),
        metavar="EXT",
        help="output formats per item (default: bvh trc; also csv, npz, c3d, ply)",
    )
    p.add_argument("--fps", type=float, default=None, help="capture rate in Hz (default: each file's, else 10)")
    p.add_argument(
        "--voxel-mm",
        type=float,
        default=None,
        help="voxel edge in mm: of .npy files that store none, and of the recordings' capture (default 50)",
    )
    p.add_argument(
        "--capture-frames", default=None, metavar="START:STOP[:STEP]", help="frames of the recordings' videos"
    )
    p.add_argument(
        "--plate-free", action="store_true", help="recordings: plate-free silhouettes even with a masks folder"
    )
    p.add_argument(
        "--channel-order", default="ZXY", metavar="ORDER", help="Euler order of the BVH channels (default ZXY)"
    )
    p.add_argument("--units", choices=["mm", "cm", "m"], default=None, help="length unit (default: TRC m, others mm)")
    p.add_argument("--up", choices=["z", "y"], default="z", help="up axis of the files' world (default z)")
    p.add_argument(
        "--cutoff-hz", type=float, default=None, metavar="HZ", help="low-pass cutoff (default min(6, 0.3 fps); 0: off)"
    )
    p.add_argument("--no-ghosts", action="store_true", help="keep limbs no camera confirms")
    p.add_argument(
        "--refine",
        default=None,
        choices=list(SOLVERS),
        metavar="SOLVER",
        help=f"polish every frame's pose with SOLVER: {', '.join(SOLVERS)}",
    )
    p.add_argument(
        "--config", type=Path, default=None, metavar="FILE", help="a TOML settings file (options override it)"
    )
    p.add_argument("--no-cache", action="store_true", help="no persistent compilation cache (also NSSJAX_CACHE=0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no line per item")
    p.set_defaults(func=main)
    return p


def _options(args) -> RunOptions:
    config, refine = config_and_refine(args.config, args.refine)
    return RunOptions(
        fps=args.fps, voxel_mm=args.voxel_mm, cutoff_hz=args.cutoff_hz, refine=refine, units=args.units, up=args.up,
        channel_order=args.channel_order, ghosts=not args.no_ghosts, config=config,
    )  # fmt: skip


def main(args: argparse.Namespace) -> int:
    """Run ``nssjax batch``; returns the exit status (0 all done, 1 a failed item or an error nssjax explains)."""
    options = _options(args)
    capture = CaptureOptions(
        voxel_mm=50.0 if args.voxel_mm is None else args.voxel_mm, frames=args.capture_frames,
        use_masks=not args.plate_free,
    )  # fmt: skip

    def say(line: str) -> None:  # on a terminal, over the progress bar's line
        print(f"{chr(13) + chr(27) + '[K' if sys.stderr.isatty() else ''}nssjax batch: {line}", file=sys.stderr)

    result = run_many(
        args.inputs, args.out_dir, options, formats=args.formats, capture=capture, jobs=args.jobs,
        scheduler=args.scheduler, cache=not args.no_cache, progress=not args.quiet,
        say=None if args.quiet else say,
    )  # fmt: skip
    print(result.table())
    if result.failures:
        print(f"nssjax batch: {len(result.failures)} item(s) failed (each folder's {REPORT_NAME} has the error):",
              file=sys.stderr)  # fmt: skip
        for r in result.failures:
            print(f"  {r.name} ({r.input}): {r.error}", file=sys.stderr)
        return 1
    return 0
