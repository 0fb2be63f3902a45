"""The items of a batch (``nssjax batch``): one per input, a volume or sequence file, a folder of frame files or
a recording folder (a calibration file and one video per camera, as :mod:`nssjax.batch` describes), each with
its output folder; and a recording's capture into volumes with ``nssjax capture``'s code.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..constraints import Real, validate
from ..errors import InvalidInputError

__all__ = ["CaptureOptions", "Item", "find_items", "input_bytes", "capture_recording"]

VOLUME_SUFFIXES = (".npz", ".npy")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")
REPORT_NAME = "report.json"
CAPTURED_NAME = "volumes.npz"
DEFAULT_FORMATS = ("bvh", "trc")


@dataclass(frozen=True)
class CaptureOptions:
    """How a recording item is carved (``nssjax capture``'s options): voxel edge in mm, the frames
    (``START:STOP[:STEP]`` of the videos, None: all) and silhouettes from its ``masks*`` folder when
    it has one (``use_masks``), else plate-free."""

    voxel_mm: float = 50.0
    frames: str | None = None
    use_masks: bool = True

    _constraints = {"voxel_mm": Real(0.0, lo_open=True)}
    _cli_flags = {"voxel_mm": "--voxel-mm"}

    def __post_init__(self) -> None:
        from ..capture.cli import _slice

        validate(self)
        if self.frames is not None:
            try:
                _slice(str(self.frames))
            except argparse.ArgumentTypeError as exc:
                raise InvalidInputError(f"--capture-frames: {exc}") from exc


@dataclass(frozen=True)
class Item:
    """One sequence of a batch: its input, its kind (``volumes``, ``frames`` or ``recording``; ``None``
    when the input is not one of them: the task reports why) and its output folder."""

    name: str
    input: Path
    kind: str | None
    folder: Path

    @property
    def report(self) -> Path:
        return self.folder / REPORT_NAME


def _stem(path: Path) -> str:
    return path.name[: -len(path.suffix)] if path.suffix.lower() in VOLUME_SUFFIXES else path.name


def _kind(path: Path) -> str | None:
    if path.is_file():
        return "volumes" if path.suffix.lower() in VOLUME_SUFFIXES else None
    if not path.is_dir():
        return None
    if any(p.suffix.lower() in VOLUME_SUFFIXES and not p.name.startswith(".") for p in path.iterdir()):
        return "frames"
    if _videos(path):
        return "recording"
    return None


def _names(paths: Sequence[Path]) -> list[str]:
    """Each input's item name: its stem, with as many parent folders (``parent_stem``) as it takes to
    tell inputs of the same stem apart."""
    parts = [[*p.resolve().parent.parts[1:], _stem(p)] for p in paths]
    depth = [1] * len(paths)
    while True:
        names = ["_".join(pp[-d:]) for pp, d in zip(parts, depth, strict=True)]
        clash = {n for n in names if names.count(n) > 1}
        if not clash:
            return names
        grown = False
        for i, n in enumerate(names):
            if n in clash and depth[i] < len(parts[i]):
                depth[i] += 1
                grown = True
        if not grown:  # the same path twice
            dup = sorted(str(paths[i]) for i, n in enumerate(names) if n in clash)
            raise InvalidInputError(f"the same input is given twice: {', '.join(dup)}")


def find_items(inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike) -> list[Item]:
    """The batch's items in input order (see ``nssjax.batch``); raises InvalidInputError for an
    empty list or an input given twice. An input that is missing or of no known kind still becomes
    an item (kind None), so that its task records the error and the others run."""
    paths = [Path(p) for p in inputs]
    if not paths:
        raise InvalidInputError("no input: give volume files, frame folders or recording folders")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out-dir {out} is a file; give a folder (it is created)")
    names = _names(paths)
    return [Item(n, p, _kind(p), out / n) for n, p in zip(names, paths, strict=True)]


def input_bytes(item: Item) -> int:
    """The size of an item's input in bytes (its file; a frame folder's volume files; a recording's
    videos), the batch's estimate of its work: items are submitted largest first. 0 for an input
    that does not exist or is of no known kind (its task fails at once)."""
    try:
        if item.kind == "volumes":
            return item.input.stat().st_size
        if item.kind == "frames":
            return sum(p.stat().st_size for p in item.input.iterdir()
                       if p.suffix.lower() in VOLUME_SUFFIXES and not p.name.startswith("."))  # fmt: skip
        if item.kind == "recording":
            return sum(p.stat().st_size for p in _videos(item.input))
    except OSError:
        return 0
    return 0


def _natural(paths):
    from ..capture.masks import natural_key

    return sorted(paths, key=lambda p: natural_key(p.name))


def _videos(folder: Path) -> list[Path]:
    for d in (folder, folder / "videos"):
        if d.is_dir():
            vids = [p for p in d.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES]
            if vids:
                return _natural(vids)
    return []


def _rig_file(folder: Path) -> Path:
    found: dict[str, list[Path]] = {"toml": [], "qualisys": [], "easymocap": []}
    for d in (folder, folder / "calibration"):
        if not d.is_dir():
            continue
        for p in d.iterdir():
            name = p.name.lower()
            if name.endswith(".toml"):
                found["toml"].append(p)
            elif name.endswith((".qca.txt", ".qca")):
                found["qualisys"].append(p)
            elif name == "intri.yml" and (d / "extri.yml").is_file():
                found["easymocap"].append(d)
    for kind in found:  # a Pose2Sim folder holds the same calibration as TOML and as Qualisys: TOML first
        if len(found[kind]) == 1:
            return found[kind][0]
        if len(found[kind]) > 1:
            raise InvalidInputError(
                f"recording {folder}: {len(found[kind])} calibration files ({', '.join(p.name for p in found[kind])}); "
                "keep one, or capture it with `nssjax capture RIG VIDEOS...` and give the volumes"
            )
    raise InvalidInputError(
        f"recording {folder}: no calibration file (*.toml, *.qca.txt or intri.yml + extri.yml, at its top or in "
        "calibration/)"
    )


def _mask_folders(folder: Path, n: int) -> list[Path] | None:
    sets = [d for d in folder.iterdir() if d.is_dir() and d.name.lower().startswith("masks")]
    if len(sets) != 1:
        return None
    cams = _natural([d for d in sets[0].iterdir() if d.is_dir()])
    return cams if len(cams) == n else None


def capture_recording(folder: Path, output: Path, options: CaptureOptions = CaptureOptions()) -> Path:  # noqa: B008
    """Carve a recording folder into ``output`` (a sequence ``.npz`` with its capture record) with
    ``nssjax capture``'s code; the silhouettes from its ``masks*`` folder, else plate-free."""
    from ..capture.cli import _capture
    from ..capture.cli import add_parser as add_capture_parser

    videos = _videos(folder)
    if not videos:
        raise InvalidInputError(f"recording {folder}: no video ({', '.join(VIDEO_SUFFIXES)}) at its top or in videos/")
    rig = _rig_file(folder)
    argv = ["capture", str(rig), *map(str, videos), "-o", str(output), "--voxel-mm", str(options.voxel_mm), "--quiet"]
    masks = _mask_folders(folder, len(videos)) if options.use_masks else None
    if masks is not None:
        argv += ["--masks", *map(str, masks)]
    if options.frames is not None:
        argv += ["--frames", options.frames]
    parser = add_capture_parser(argparse.ArgumentParser(prog="nssjax batch").add_subparsers())
    parser.exit_on_error = False
    try:
        args = parser.parse_args(argv[1:])
    except (argparse.ArgumentError, SystemExit) as exc:
        raise InvalidInputError(f"recording {folder}: the capture's options: {exc}") from exc
    _capture(args)
    return output
