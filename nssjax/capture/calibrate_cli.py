"""``nssjax calibrate --board chessboard --board-size 9 6 --square-mm 30 --intrinsics V1 V2 ...
--extrinsics E1 E2 ... -o Calib.toml``: a multi-camera calibration from board recordings.

Intrinsics (K and distortion k1, k2, p1, p2, k3) come from one video or image folder per camera
in which the board moves about (:func:`nssjax.capture.calibration.calibrate_intrinsics`, on
``--intrinsics-frames`` frames spread over the recording), or from an existing rig file
(``--intrinsics-from``). Extrinsics come from one video or image folder per camera of a board
that does not move and that every camera sees at once (:func:`calibrate_extrinsics`): the board
is the world frame (origin at its first corner, x along a row, y along a column, z = 0 on the
board; mm). The rig is written as the TOML calibration of Pose2Sim, Anipose and FreeMoCap
(:func:`nssjax.capture.rigfiles.write_toml_rig`, translations in ``--unit``), which
``nssjax capture`` reads. The RMS reprojection error of every camera is printed on stdout, and a
warning goes to stderr for each above ``--max-error-px``.

Exit status: 0 done (warnings included), 1 an error nssjax explains (the board not found, too
few usable views, unreadable files), 2 a usage error.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from .calibration import BoardView, Chessboard

__all__ = ["add_parser", "main", "CameraReport", "calibrate_rig"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``calibrate`` sub-command on an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate cameras from chessboard / ChArUco recordings; writes a Pose2Sim/Anipose TOML rig",
        description=(
            "Intrinsics from board videos or image folders (one per camera), extrinsics from a still board "
            "seen by every camera at once; writes the rig as the TOML calibration of Pose2Sim, Anipose and "
            "FreeMoCap (for `nssjax capture`) and prints each camera's RMS reprojection error."
        ),
    )
    p.add_argument(
        "--board", choices=("chessboard", "charuco"), default="chessboard",
        help="board type (default chessboard)",
    )  # fmt: skip
    p.add_argument(
        "--board-size", type=int, nargs=2, required=True, metavar=("COLUMNS", "ROWS"),
        help="chessboard: inner corners per row and per column (OpenCV's pattern size, e.g. 9 6); "
        "charuco: squares in x and y",
    )  # fmt: skip
    p.add_argument("--square-mm", type=float, required=True, help="edge of one board square in mm")
    p.add_argument("--marker-mm", type=float, default=None, help="charuco: edge of the ArUco markers in mm")
    p.add_argument("--dictionary", default="DICT_4X4_50", help="charuco: ArUco dictionary (default DICT_4X4_50)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--intrinsics", type=Path, nargs="+", metavar="SRC",
        help="one video or image folder per camera in which the board moves about (fill the image, vary the tilt)",
    )  # fmt: skip
    src.add_argument(
        "--intrinsics-from", type=Path, default=None, metavar="RIG",
        help="take the intrinsics (and camera names) of this rig file instead",
    )  # fmt: skip
    p.add_argument(
        "--extrinsics", type=Path, nargs="+", default=None, metavar="SRC",
        help="one video or image folder per camera of a still board that all cameras see (the world frame); "
        "without it only the intrinsics are written (every camera at the origin)",
    )  # fmt: skip
    p.add_argument("--names", nargs="+", default=None, help="camera names (default cam1, cam2, ...)")
    p.add_argument(
        "--intrinsics-frames", type=int, default=40, metavar="N",
        help="frames spread over each intrinsics recording that are searched for the board (default 40)",
    )  # fmt: skip
    p.add_argument(
        "--extrinsics-frames", type=int, default=10, metavar="N",
        help="frames spread over each extrinsics recording that are searched for the board (default 10)",
    )  # fmt: skip
    p.add_argument(
        "--orientation-prior", type=Path, default=None, metavar="RIG",
        help="a rough rig (an older calibration) that picks the corner order of a chessboard that looks the "
        "same after a half turn (columns + rows even) consistently across cameras",
    )  # fmt: skip
    p.add_argument(
        "--max-error-px", type=float, default=1.0,
        help="warn (on stderr) about a camera whose RMS reprojection error exceeds this (default 1 px)",
    )  # fmt: skip
    p.add_argument("--unit", choices=("m", "mm"), default="m", help="length unit of the TOML's translations")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="FILE", help="output rig file (.toml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (results and warnings still print)")
    p.set_defaults(func=main)
    return p


@dataclass(frozen=True)
class CameraReport:
    """What calibration found for one camera: RMS reprojection errors in px (None: not done
    here) and the views / frames used of those tried."""

    name: str
    intrinsics_rms_px: float | None
    intrinsics_views: tuple[int, int] | None
    extrinsics_rms_px: float | None
    extrinsics_frames: tuple[int, int] | None

    def line(self) -> str:
        parts = [self.name + ":"]
        if self.intrinsics_rms_px is not None:
            used, tried = self.intrinsics_views
            parts.append(f"intrinsics {self.intrinsics_rms_px:.3f} px RMS ({used} of {tried} views)")
        if self.extrinsics_rms_px is not None:
            used, tried = self.extrinsics_frames
            parts.append(f"extrinsics {self.extrinsics_rms_px:.3f} px RMS (board in {used} of {tried} frames)")
        return " ".join(parts[:2]) + ("; " + parts[2] if len(parts) > 2 else "")


def _patch_mean(gray: np.ndarray, xy: np.ndarray) -> float | None:
    """Mean grey level of the 3 x 3 pixels around ``xy`` (None: outside the image)."""
    x, y = np.round(xy).astype(int)
    h, w = gray.shape
    if not (1 <= x < w - 1 and 1 <= y < h - 1):
        return None
    return float(gray[y - 1 : y + 2, x - 1 : x + 2].mean())


@dataclass(frozen=True)
class _OrientedChessboard(Chessboard):
    """A chessboard whose corners are always listed from the same physical corner of the board.

    OpenCV's detectors may list the corners of any chessboard from either end (the grid looks the
    same after a half turn), so two cameras can put the world origin at opposite corners. When
    ``columns + rows`` is odd the squares tell the ends apart: the square diagonally outside the
    first inner corner is black (as :meth:`Chessboard.texture` and OpenCV's pattern draw it) and the
    one outside the last is white; a detection listed from the white end is reversed. (A board with
    ``columns + rows`` even is black at both ends: ``--orientation-prior`` resolves it.)
    """

    def detect(self, image: np.ndarray) -> BoardView | None:
        view = super().detect(image)
        if view is None or self.half_turn_symmetric:
            return view
        from .calibration import _gray

        gray = _gray(image)
        pts = view.image_points.reshape(self.rows, self.columns, 2)

        def outside(c, a, b):  # the centre of the square diagonally outside corner c
            return c - 0.5 * (a - c) - 0.5 * (b - c)

        first = _patch_mean(gray, outside(pts[0, 0], pts[0, 1], pts[1, 0]))
        last = _patch_mean(gray, outside(pts[-1, -1], pts[-1, -2], pts[-2, -1]))
        if first is not None and last is not None and first > last:
            return BoardView(view.object_points, view.image_points[::-1].copy())
        return view


def _board(args):
    from .calibration import CharucoBoard

    cols, rows = args.board_size
    if args.board == "chessboard":
        if args.marker_mm is not None:
            raise InvalidInputError("--marker-mm is for --board charuco; a chessboard has no markers")
        return _OrientedChessboard(cols, rows, args.square_mm)
    if args.marker_mm is None:
        raise InvalidInputError("--board charuco needs --marker-mm, the edge of its ArUco markers in mm")
    return CharucoBoard(cols, rows, args.square_mm, args.marker_mm, dictionary=args.dictionary)


def _frames(source: Path, k: int, label: str, show: bool) -> Iterator[np.ndarray]:
    """``k`` frames spread over a video or image folder, with a progress bar."""
    from .._progress import progress
    from .masks import iter_source_frames, source_info

    n = source_info(source).n_frames
    if n < 1:
        raise InvalidInputError(f"{source} holds no frame")
    idx = np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))
    for _, frame in progress(iter_source_frames(source, idx), total=len(idx), label=label, enabled=show):
        yield frame


def calibrate_rig(
    board,
    *,
    intrinsics: Sequence[Path] | None = None,
    intrinsics_rig=None,
    extrinsics: Sequence[Path] | None = None,
    names: Sequence[str] | None = None,
    intrinsics_frames: int = 40,
    extrinsics_frames: int = 10,
    orientation_prior=None,
    progress: bool = False,
):
    """The rig and one :class:`CameraReport` per camera (see the module docstring).

    Raises:
        InvalidInputError: inconsistent inputs (counts, image sizes).
        CalibrationError: the board not found, too few usable views.
    """
    from .calibration import calibrate_extrinsics, calibrate_intrinsics
    from .cameras import Rig
    from .masks import source_info

    if (intrinsics is None) == (intrinsics_rig is None):
        raise InvalidInputError("give either intrinsics recordings or a rig whose intrinsics to use")
    n = len(intrinsics) if intrinsics is not None else len(intrinsics_rig)
    if names is not None and len(names) != n:
        raise InvalidInputError(f"{len(names)} --names for {n} cameras")
    if names is not None and len(set(names)) != len(names):
        raise InvalidInputError(f"--names must differ, got {list(names)}")
    if extrinsics is not None and len(extrinsics) != n:
        raise InvalidInputError(f"{len(extrinsics)} extrinsics recordings for {n} cameras (one per camera)")
    for path in [*(intrinsics or ()), *(extrinsics or ())]:
        if not path.exists():
            raise InvalidInputError(f"recording {path} does not exist (a video file or an image folder)")
    if intrinsics_rig is not None and extrinsics is None:
        raise InvalidInputError("--intrinsics-from needs --extrinsics: there is nothing else to calibrate")
    default_names = [f"cam{i + 1}" for i in range(n)] if intrinsics is not None else list(intrinsics_rig.names)
    names = list(names) if names is not None else default_names
    cams, reports = [], {}
    if intrinsics is not None:
        for name, src in zip(names, intrinsics, strict=True):
            res = calibrate_intrinsics(
                _frames(src, intrinsics_frames, f"intrinsics {name}", progress), board, name=name
            )
            cams.append(res.camera)
            reports[name] = [res.rms_px, (res.n_used, res.n_tried)]
    else:
        cams = [c.with_name(name) for c, name in zip(intrinsics_rig, names, strict=True)]
        reports = {name: [None, None] for name in names}
    if extrinsics is None:
        rig = Rig(tuple(cams))
        return rig, [CameraReport(nm, *reports[nm], None, None) for nm in names]
    for cam, src in zip(cams, extrinsics, strict=True):
        size = source_info(src).size
        if cam.image_size is not None and tuple(cam.image_size) != tuple(size):
            raise InvalidInputError(
                f"camera {cam.name}: its intrinsics are for {cam.image_size[0]}x{cam.image_size[1]} images but "
                f"{src} is {size[0]}x{size[1]}; record both at the same resolution"
            )
    frames = [
        _frames(src, extrinsics_frames, f"extrinsics {c.name}", progress)
        for c, src in zip(cams, extrinsics, strict=True)
    ]
    ext = calibrate_extrinsics(cams, frames, board, orientation_prior=orientation_prior)
    out = []
    for nm in names:
        pose = ext.poses[nm]
        out.append(CameraReport(nm, *reports[nm], pose.rms_px, (pose.n_used, pose.n_tried)))
    return ext.rig, out


def _warn(msg: str) -> None:
    print(f"nssjax calibrate: warning: {msg}", file=sys.stderr)


def main(args: argparse.Namespace) -> int:
    """Run ``nssjax calibrate``; returns the exit status (errors are raised as NssjaxError)."""
    from ..io.atomic import check_output_path
    from .formats import read_rig
    from .rig_toml import write_toml_rig

    if args.out.suffix.lower() != ".toml":
        raise InvalidInputError(f"--out {args.out} must end in .toml (the Pose2Sim / Anipose calibration)")
    inputs = [args.intrinsics_from, args.orientation_prior]
    if any(p is not None and p.resolve() == args.out.resolve() for p in inputs):
        raise InvalidInputError(f"--out {args.out} is one of the input rigs; inputs are never overwritten")
    check_output_path(args.out)
    if not (np.isfinite(args.max_error_px) and args.max_error_px > 0):
        raise InvalidInputError(f"--max-error-px must be a positive number of pixels, got {args.max_error_px}")
    for opt in ("intrinsics_frames", "extrinsics_frames"):
        if getattr(args, opt) < 1:
            raise InvalidInputError(f"--{opt.replace('_', '-')} must be at least 1, got {getattr(args, opt)}")
    board = _board(args)
    rig, reports = calibrate_rig(
        board,
        intrinsics=args.intrinsics,
        intrinsics_rig=read_rig(args.intrinsics_from) if args.intrinsics_from is not None else None,
        extrinsics=args.extrinsics,
        names=args.names,
        intrinsics_frames=args.intrinsics_frames,
        extrinsics_frames=args.extrinsics_frames,
        orientation_prior=read_rig(args.orientation_prior) if args.orientation_prior is not None else None,
        progress=not args.quiet,
    )
    write_toml_rig(args.out, rig, unit=args.unit)
    for r in reports:
        print(r.line())
        for what, rms in (("intrinsic", r.intrinsics_rms_px), ("extrinsic", r.extrinsics_rms_px)):
            if rms is not None and rms > args.max_error_px:
                _warn(
                    f"camera {r.name}: the {what} RMS reprojection error {rms:.2f} px exceeds --max-error-px "
                    f"{args.max_error_px:g} (a blurred or moving board, the wrong --board-size or --square-mm, "
                    "or too few varied views)"
                )
    if args.extrinsics is None:
        _warn("no --extrinsics: the rig holds intrinsics only (every camera at the origin)")
    print(f"wrote {args.out}: {len(rig)} cameras")
    return 0
