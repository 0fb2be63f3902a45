"""One sequence from its input file to its output files and run report: the body of ``nssjax run``.

The command line and a batch worker (``nssjax batch``) run the same code::

    from nssjax.runner import RunOptions, run_file

    report = run_file(Path("wave.npz"), [Path("out/wave.bvh"), Path("out/wave.csv")], RunOptions(refine="lm"))

``check_run`` makes every check that can fail before the work (input present, output formats and
folders, option values, the capture record an overlay needs); ``run_file`` calls it first, then
loads the frames, runs :func:`nssjax.run_sequence`, writes the outputs atomically (format from the
extension: :data:`nssjax.io.outputs.OUTPUT_FORMATS`) and the run report (``report.json`` beside the
first output unless ``RunOptions.report`` says otherwise; :mod:`nssjax.io.report`). A run that fails
after the checks still writes its report, with ``"status": "failed"`` and the error, then raises.

Diagnostics (the input has no frame rate, the ghost test is on, the motion's warnings) go to
``say`` one line at a time, without the ``nssjax run:`` prefix; results are in the returned report.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .constraints import AnyOf, Boolean, InstanceOf, Integer, OneOf, Real, validate
from .errors import DataNotFoundError, InvalidInputError, NssjaxError

if TYPE_CHECKING:
    from .config import Config

__all__ = ["DEFAULT_FPS", "RunOptions", "check_run", "config_and_refine", "load_frames", "run_file", "subject_outputs"]

DEFAULT_FPS = 10.0
"""The frame rate of an input that stores none and is given none (the paper's 10 Hz)."""

UP_CHOICES = ("z", "y")


def _solvers() -> tuple[str, ...]:
    from .refine.config import SOLVERS

    return tuple(SOLVERS)


def _path_or_none(value, name: str) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)) or not str(value):
        raise InvalidInputError(f"RunOptions.{name} must be a path or None, got {value!r}")
    return Path(value)


@dataclass(frozen=True)
class RunOptions:
    """The settings of one ``nssjax run`` (the data, input and outputs, are ``run_file``'s arguments).

    Args:
        fps: capture rate in Hz; None: the file's, else :data:`DEFAULT_FPS`.
        voxel_mm: voxel edge in mm for volume files that store none (``.npy``).
        cutoff_hz: the low-pass cutoff of the sequence pass (``--cutoff-hz``; overrides
            ``config.sequence.cutoff_hz``); None: ``config.sequence``'s (default ``min(6, 0.3 fps)``),
            0: no filtering.
        refine: polish every frame's pose against its voxels (``--refine``; overrides
            ``config.refine``): a solver name (``nssjax.refine.config.SOLVERS``) or a
            ``nssjax.refine.RefineConfig``; None: ``config.refine``'s (default: no refinement).
        units: length unit of the output files (``mm``, ``cm``, ``m``); None: each format's
            default (TRC m, every other format mm).
        up: up axis of the output files' world, ``"z"`` (the volumes') or ``"y"``.
        channel_order: Euler order of the BVH channels and of the CSV joint angles.
        ghosts: test a captured sequence's limbs against its cameras (drop ghosts of the hull).
        overlay: folder for the skeleton drawn over each camera's frames (needs a capture record).
        figures: folder for the paper's figures and an animation.
        report: where the run report goes; None: ``report.json`` in the first output's folder.
        config: the settings (``nssjax.Config``, with the sequence pass's in ``config.sequence``
            and the refinement in ``config.refine``); None: defaults. ``pipeline_config()`` is
            ``config`` with ``cutoff_hz`` and ``refine`` applied: what ``run_sequence`` gets.
        subjects: 1 (the largest body of each frame), ``"all"`` or N: every body tracked
            (``nssjax.sequence.subjects``), each subject's outputs named ``<stem>_s<i><ext>``.
    """

    fps: float | None = None
    voxel_mm: float | None = None
    cutoff_hz: float | None = None
    refine: object | None = None  # str (solver name) | RefineConfig | None
    units: str | None = None
    up: str = "z"
    channel_order: str = "ZXY"
    ghosts: bool = True
    overlay: Path | None = None
    figures: Path | None = None
    report: Path | None = None
    config: Config | None = None
    subjects: int | str = 1

    _constraints = {
        "fps": Real(0.0, lo_open=True, none=True),
        "voxel_mm": Real(0.0, lo_open=True, none=True),
        "cutoff_hz": Real(0.0, none=True),  # 0: no filtering
        "units": OneOf("mm", "cm", "m", None),
        "up": OneOf(*UP_CHOICES),
        "channel_order": InstanceOf(str, "a string like 'ZXY'"),
        "ghosts": Boolean(),
        "config": InstanceOf("nssjax.config:Config", "an nssjax.Config", none=True),
        "subjects": AnyOf(OneOf("all"), Integer(1)),
    }
    _cli_flags = {
        "fps": "--fps", "voxel_mm": "--voxel-mm", "cutoff_hz": "--cutoff-hz", "units": "--units", "up": "--up",
        "channel_order": "--channel-order", "subjects": "--subjects",
    }  # fmt: skip

    def __post_init__(self) -> None:
        from .kinematics.rotations import _order
        from .refine import RefineConfig

        validate(self)
        r = self.refine  # a solver's name or a RefineConfig: the solvers' list is imported late
        if r is not None and not isinstance(r, RefineConfig):
            if not isinstance(r, str) or r not in _solvers():
                raise InvalidInputError(
                    f"RunOptions.refine (--refine) must be a solver, one of {', '.join(_solvers())}, a "
                    f"nssjax.refine.RefineConfig or None, got {r!r}"
                )
        try:
            _order(self.channel_order)
        except NssjaxError as exc:
            raise InvalidInputError(f"--channel-order {self.channel_order!r}: {exc}") from exc
        set_ = object.__setattr__
        for name in ("fps", "voxel_mm", "cutoff_hz"):
            if getattr(self, name) is not None:
                set_(self, name, float(getattr(self, name)))
        for name in ("overlay", "figures", "report"):
            set_(self, name, _path_or_none(getattr(self, name), name))
        set_(self, "subjects", self.subjects if isinstance(self.subjects, str) else int(self.subjects))

    def pipeline_config(self) -> Config:
        """The ``Config`` the run uses: ``config`` (or the defaults) with ``cutoff_hz`` applied to
        its ``sequence`` and ``refine`` (a solver's name: that solver, ``RefineConfig``'s other
        defaults) replacing its ``refine``."""
        from .config import Config
        from .refine import RefineConfig, solver_named

        cfg = self.config or Config()
        changes = {}
        if self.cutoff_hz is not None:
            changes["sequence"] = dataclasses.replace(cfg.sequence, cutoff_hz=self.cutoff_hz)
        if self.refine is not None:
            r = self.refine
            changes["refine"] = r if isinstance(r, RefineConfig) else RefineConfig(solver=solver_named(r))
        return dataclasses.replace(cfg, **changes) if changes else cfg

    def refine_config(self):
        """The ``RefineConfig`` of the refinement, or None (``pipeline_config().refine``)."""
        return self.pipeline_config().refine

    def sequence_config(self):
        """The ``SequenceConfig`` the run uses (``pipeline_config().sequence``)."""
        return self.pipeline_config().sequence

    def report_path(self, outputs: Sequence[Path]) -> Path:
        if self.report is not None:
            return self.report
        return Path(outputs[0]).parent / "report.json"


def config_and_refine(settings_path, refine_name: str | None):
    """A command's ``--config`` settings file and ``--refine SOLVER`` (over it): ``(the file's Config or
    None, the refinement for RunOptions.refine or None)``. The named solver replaces the file's
    refinement's solver and keeps its tolerances; without a file's refinement it is the name."""
    config = refine = None
    if settings_path is not None:
        from .settings_file import load_settings

        config = load_settings(settings_path).pipeline  # with the file's sequence and refine settings
    if refine_name is not None:
        from .refine.config import solver_named, solver_tolerances

        file_refine = None if config is None else config.refine
        if file_refine is None:
            refine = refine_name
        else:
            refine = dataclasses.replace(
                file_refine, solver=solver_named(refine_name, *solver_tolerances(file_refine.solver))
            )
    return config, refine


def load_frames(path: Path, voxel_mm: float | None):
    """``(volumes, stored fps or None)`` of a volume file, a sequence file or a folder of frame
    files (natural order: frame1, frame2, frame10)."""
    from .capture.masks import natural_key
    from .io import load_sequence, sequence_fps

    path = Path(path)
    vs = None if voxel_mm is None else float(voxel_mm)
    if path.is_dir():
        files = sorted(
            (p for p in path.iterdir() if p.suffix in (".npz", ".npy") and not p.name.startswith(".")),
            key=lambda p: natural_key(p.name),
        )
        if not files:
            raise DataNotFoundError(f"{path} holds no .npz or .npy volume files")
        vols = [v for f in files for v in load_sequence(f, voxel_size=vs)]
        return vols, None  # mixed voxel sizes: run_sequence warns
    if not path.exists():
        raise DataNotFoundError(f"input {path} does not exist")
    return load_sequence(path, voxel_size=vs), sequence_fps(path)


def capture_record(path: Path):
    """The capture record of a sequence file (``nssjax capture`` writes one), else None."""
    from .io.volumes import load_capture

    path = Path(path)
    if path.is_dir() or path.suffix != ".npz" or not path.exists():
        return None
    return load_capture(path)


def _check_folder_option(path: Path | None, flag: str) -> None:
    if path is not None and path.exists() and not path.is_dir():
        raise InvalidInputError(f"{flag} {path} is a file; give a folder (it is created)")


def _check_name_length(path: Path, flag: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        return  # check_output_path says the folder is missing
    limit = os.pathconf(parent, "PC_NAME_MAX")
    if len(os.fsencode(path.name)) + 24 > limit:  # the atomic write's temporary name is longer
        raise InvalidInputError(f"{flag} {path.name[:40]}...: the name is too long for the file system ({limit} bytes)")


def _check_overlay(input: Path, overlay: Path, capture) -> None:
    if capture is None:
        raise InvalidInputError(
            f"--overlay: {input} has no capture record (the rig and videos it was carved from); "
            "only sequences written by `nssjax capture` have one"
        )
    for v in [*capture.videos, *(capture.masks or ())]:
        if not Path(v).exists():
            raise InvalidInputError(f"--overlay: {v}, recorded in {input}, does not exist (moved?)")


def _check(input: Path, outputs: Sequence[Path], options: RunOptions):
    """check_run, returning the checked outputs and the capture record (read once)."""
    from .io.atomic import check_output_path
    from .io.outputs import check_output_paths

    if not isinstance(options, RunOptions):
        raise InvalidInputError(f"options must be a nssjax.runner.RunOptions, got {type(options).__name__}")
    input = Path(input)
    if not input.exists():
        raise DataNotFoundError(f"input {input} does not exist")
    outs = check_output_paths([Path(o) for o in outputs])
    inp = input.resolve()
    for o in outs:
        if o.resolve() == inp:
            raise InvalidInputError(f"--output {o} is the input file; the input is never overwritten")
    report = options.report_path(outs)
    if report.resolve() in {o.resolve() for o in outs} or report.resolve() == inp:
        raise InvalidInputError(f"--report {report} is also an output or the input; give the report its own file")
    check_output_path(report)
    for out, flag in [*((o, "--output") for o in outs), (report, "--report")]:
        _check_name_length(out, flag)
    _check_folder_option(options.figures, "--figures")
    _check_folder_option(options.overlay, "--overlay")
    capture = capture_record(input) if (options.ghosts or options.overlay is not None) else None
    if options.overlay is not None:
        _check_overlay(input, options.overlay, capture)
    return outs, report, capture


def check_run(input: Path, outputs: Sequence[Path], options: RunOptions) -> None:
    """Every check ``run_file`` makes before any work; raises nssjax's own error naming the problem."""
    _check(input, outputs, options)


def _say(say: Callable[[str], None] | None, line: str) -> None:
    if say is not None:
        say(line)


def run_file(
    input: Path,
    outputs: Sequence[Path],
    options: RunOptions = RunOptions(),  # noqa: B008 (immutable)
    *,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
) -> dict:
    """Run nssjax on ``input`` (a volume file, a sequence file or a folder of frame files), write
    ``outputs`` (the format from each extension) and the run report; return the report (a dict,
    as written: :func:`nssjax.io.report.build_report`)."""
    from .io.outputs import write_outputs
    from .io.report import build_report, write_report
    from .sequence import run_sequence

    t_start = time.perf_counter()
    outs, report_path, capture = _check(input, outputs, options)
    input = Path(input)
    timings: dict[str, float] = {}
    state: dict = {"volumes": None, "motion": None, "written": [], "fps": options.fps}
    messages: list[str] = []

    def tell(line: str) -> None:
        messages.append(line)
        _say(say, line)

    try:
        t = time.perf_counter()
        vols, stored_fps = load_frames(input, options.voxel_mm)
        state["volumes"] = vols
        timings["load"] = time.perf_counter() - t
        fps = options.fps if options.fps is not None else (stored_fps or DEFAULT_FPS)
        state["fps"] = fps
        if options.fps is None and stored_fps is None:
            tell(f"the input stores no frame rate; using {DEFAULT_FPS:g} Hz (pass --fps)")
        cameras = None
        if capture is not None and options.ghosts:
            cameras = capture.rig
            tell(f"ghost limbs tested against the {len(cameras)} cameras of the capture record")
        if options.overlay is not None:
            options.overlay.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        motion = run_sequence(
            vols, options.pipeline_config(), fps=fps, progress=progress, cameras=cameras, subjects=options.subjects
        )
        timings["sequence"] = time.perf_counter() - t
        if options.subjects != 1:  # a Subjects: every subject's outputs, then the report lists them
            return _write_subjects(motion, input, outs, report_path, vols, options, fps, timings, messages, tell,
                                   t_start)  # fmt: skip
        state["motion"] = motion
        t = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            state["written"] = write_outputs(
                motion, outs, units=options.units, up=options.up, channel_order=options.channel_order
            )
        timings["write"] = time.perf_counter() - t
        for w in dict.fromkeys(str(w.message) for w in caught):
            tell(f"warning: {w}")
        for w in motion.warnings:
            tell(f"warning: {w}")
        extra: dict = {}
        if options.figures is not None:
            from .demo import write_motion_figures

            t = time.perf_counter()
            extra["figures"] = [str(p) for p in write_motion_figures(motion, options.figures, outs[0].stem)]
            timings["figures"] = time.perf_counter() - t
        if options.overlay is not None:
            from .viz.overlay import draw_overlays

            t = time.perf_counter()
            extra["overlays"] = [str(p) for p in draw_overlays(motion, capture, options.overlay)]
            timings["overlay"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t_start
        report = build_report(
            motion, input=input, outputs=state["written"], volumes=vols, options=options, fps=fps,
            timings=timings, messages=messages, extra=extra,
        )  # fmt: skip
        write_report(report_path, report)
        return report
    except (NssjaxError, OSError) as exc:
        timings["total"] = time.perf_counter() - t_start
        failed = build_report(
            state["motion"], input=input, outputs=state["written"], volumes=state["volumes"], options=options,
            fps=state["fps"], timings=timings, messages=messages, error=exc,
        )  # fmt: skip
        try:
            write_report(report_path, failed)
        except (NssjaxError, OSError):  # the report is a record; the run's own error is what to raise
            pass
        raise


def subject_outputs(outputs: Sequence[Path], i: int) -> list[Path]:
    """Subject ``i``'s output files: ``<stem>_s<i><ext>`` beside each of ``outputs``."""
    return [Path(o).with_name(f"{Path(o).stem}_s{i}{Path(o).suffix}") for o in outputs]


def _write_subjects(subjects, input, outs, report_path, vols, options, fps, timings, messages, tell, t_start) -> dict:
    """``run_file``'s end for several subjects: each one's outputs, one report listing them."""
    from .io.outputs import write_outputs
    from .io.report import build_report, write_report

    t = time.perf_counter()
    written: list[Path] = []
    per_subject: list[list[Path]] = []
    for i, m in enumerate(subjects.motions):
        paths: list[Path] = []
        if getattr(m, "ok", True):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                paths = write_outputs(
                    m, subject_outputs(outs, i), units=options.units, up=options.up, channel_order=options.channel_order
                )
        else:
            tell(f"subject {i}: no motion: {m.error}")
        per_subject.append(paths)
        written += paths
    timings["write"] = time.perf_counter() - t
    for w in subjects.warnings:
        tell(f"warning: {w}")
    if options.figures is not None or options.overlay is not None:
        tell("--figures and --overlay draw one subject's motion; with --subjects they are not written")
    timings["total"] = time.perf_counter() - t_start
    report = build_report(
        None, input=input, outputs=written, volumes=vols, options=options, fps=fps, timings=timings,
        messages=messages, subjects=subjects, subject_outputs=per_subject,
    )  # fmt: skip
    write_report(report_path, report)
    return report
