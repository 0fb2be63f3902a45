"""``nssjax simulate MOTION.bvh -o DIR [--upper-body] [--config FILE.toml]``: drive the MuJoCo
humanoid with a BVH clip; writes model.xml, trajectory.npz and tracking.png, prints per-joint RMS
errors (stdout), and exits 1 when the hierarchy cannot be mapped or the simulation went unstable.
The physics settings come from the ``[simulate]`` table of ``--config`` (``SimSettings``);
``--timestep`` overrides it."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

__all__ = ["add_parser"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``simulate`` sub-command on an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "simulate",
        help="drive a simulated humanoid (MuJoCo) with a BVH motion",
        description=(
            "Build a MuJoCo humanoid from the BVH's hierarchy (capsules, three hinges per joint, PD position "
            "actuators), drive it with the motion at the physics time step and report per-joint tracking "
            "errors, stability and (floating body) whether it stayed upright. Needs pip install 'nssjax[sim]'."
        ),
    )
    p.add_argument("bvh", type=Path, help="the motion (BVH file)")
    p.add_argument("-o", "--out", type=Path, default=Path("nssjax-sim"), help="output folder (created)")
    p.add_argument("--upper-body", action="store_true", help="fixed-base upper body (Adonis-like) instead of full body")
    p.add_argument("--seconds", type=float, default=None, help="simulate only the clip's first seconds")
    p.add_argument(
        "--timestep", type=float, default=None, help="physics time step in s (default 0.002, or the --config file's)"
    )
    p.add_argument("--unit-mm", type=float, default=None, help="mm per file unit (default: guessed from stature)")
    p.add_argument("--up", default=None, help="the file's up axis: x, y, z, -x, -y, -z (default: from the motion)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument(
        "--config", type=Path, default=None, metavar="FILE",
        help="settings file (TOML, see `nssjax config`) whose [simulate] table sets the physics (SimSettings)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)
    return p


def main(args) -> int:
    from ..errors import NssjaxError
    from .drive import save_result, simulate
    from .mjcf import SimSettings

    if args.seconds is not None and not (np.isfinite(args.seconds) and args.seconds > 0):
        raise NssjaxError(f"--seconds must be a positive number of seconds, got {args.seconds}")
    if args.timestep is not None and not (np.isfinite(args.timestep) and 0 < args.timestep <= 0.05):
        raise NssjaxError(f"--timestep must be in (0, 0.05] s, got {args.timestep}")
    settings = SimSettings()
    if args.config is not None:
        from ..settings_file import load_settings

        settings = load_settings(args.config).simulate
    if args.timestep is not None:
        settings = dataclasses.replace(settings, timestep=args.timestep)
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise NssjaxError(f"--out {args.out} is an existing file; the output is a folder: name a new or existing one")

    result = simulate(
        args.bvh,
        upper_body=args.upper_body,
        settings=settings,
        unit_mm=args.unit_mm,
        up=args.up,
        max_seconds=args.seconds,
        show_progress=not args.quiet,
    )
    paths = save_result(result, args.out, plot=not args.no_plot)
    print(result.report())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    if not result.stable:  # exit 1: a failure nssjax explains, on stderr
        print(f"nssjax simulate: error: the simulation went unstable at {result.unstable_at:.3f} s "
              f"({result.message}); try a smaller --timestep or a lower frequency_hz ([simulate] of --config)",
              file=sys.stderr)  # fmt: skip
    if result.stable and result.upright is False:  # the full body fell: say why on stderr, exit 1
        print(f"nssjax simulate: the full body fell at {result.fell_at:.3f} s: {result.fall}", file=sys.stderr)
    return 0 if result.ok else 1
