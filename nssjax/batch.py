"""Many sequences at once: ``nssjax batch INPUT... --out-dir DIR`` and :func:`run_many`, on Dask distributed.

One task per input (an *item*): a volume or sequence file (``.npz``/``.npy``), a folder of frame
files, or a *recording* -- a folder with a calibration file (``*.toml``, ``*.qca.txt``, EasyMocap's
``intri.yml`` + ``extri.yml``; at its top or in ``calibration/``) and one video per camera (at its top
or in ``videos/``, natural order = the rig's order; a ``masks*`` folder with one mask folder per camera
is used as ``nssjax capture --masks``). A recording is first carved by ``nssjax capture``'s code into
``DIR/<item>/volumes.npz``. Every item then runs :func:`nssjax.runner.run_file` (``nssjax run``'s body)
and writes into its own folder ``DIR/<item>/``: ``<item>.bvh``, ``<item>.trc`` (``formats``) and
``report.json``, each file atomically, the report last.

By default the tasks run on a Dask ``LocalCluster`` of ``jobs`` single-threaded worker processes
(started by spawn; default one per core), each pinned to a core of its own: two JAX processes whose
thread pools share two cores slow a fit 4.3x, pinned 1.0x (experiments/results/concurrency_cpu.md).
``client=`` (Python) or ``--scheduler ADDRESS`` runs them on an existing cluster instead. Workers
turn on the persistent compilation cache (:mod:`nssjax.cache`), one folder shared on a machine.
Items are handed out largest input first (:func:`input_bytes`; longest-processing-time first), so
that a batch does not end waiting for one big item that started last.

A batch can be stopped and run again: an item whose report is complete
(:func:`nssjax.io.report.report_complete`) is skipped. A failing item records its error in its
folder's ``report.json`` (status ``failed``) and the others go on; the command exits 1 and lists them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .errors import InvalidInputError, NssjaxError
from .runner import RunOptions

__all__ = ["CaptureOptions", "Item", "ItemResult", "BatchResult", "find_items", "input_bytes", "run_item",
           "run_many", "add_parser", "main"]  # fmt: skip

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

    def __post_init__(self) -> None:
        from .capture.cli import _slice

        v = self.voxel_mm
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < float("inf")):
            raise InvalidInputError(f"CaptureOptions.voxel_mm (--voxel-mm) must be a positive number of mm, got {v!r}")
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


@dataclass(frozen=True)
class ItemResult:
    """What became of one item: ``status`` ``ok``, ``skipped`` (finished before) or ``failed``."""

    name: str
    input: str
    folder: str
    status: str
    frames: int | None = None
    measured: int | None = None
    filled: int | None = None
    seconds: float | None = None
    error: str | None = None


@dataclass(frozen=True)
class BatchResult:
    """Every item's :class:`ItemResult` in input order, and the batch's wall time."""

    items: tuple[ItemResult, ...]
    seconds: float

    @property
    def failures(self) -> tuple[ItemResult, ...]:
        return tuple(r for r in self.items if r.status == "failed")

    @property
    def ok(self) -> bool:
        return not self.failures

    def table(self) -> str:
        """The summary table: per item frames, measured / filled, time, status."""

        def num(v) -> str:
            return "-" if v is None else str(v)

        rows = [("item", "frames", "measured", "filled", "time (s)", "status")]
        for r in self.items:
            status = r.status if r.error is None else f"{r.status}: {r.error.splitlines()[0][:100]}"
            sec = "-" if r.seconds is None else f"{r.seconds:.1f}"
            rows.append((r.name, num(r.frames), num(r.measured), num(r.filled), sec, status))
        widths = [max(len(row[i]) for row in rows) for i in range(5)]
        lines = []
        for row in rows:
            cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:5], widths[1:], strict=True)]
            lines.append("  ".join([*cells, row[5]]))
        n_ok = sum(r.status == "ok" for r in self.items)
        n_skip = sum(r.status == "skipped" for r in self.items)
        lines.append(
            f"{len(self.items)} item(s): {n_ok} done, {n_skip} skipped (finished before), {len(self.failures)} "
            f"failed; {self.seconds:.1f} s"
        )
        return "\n".join(lines)


# --- the items ------------------------------------------------------------------------------------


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
    """The batch's items in input order (see the module docstring); raises InvalidInputError for an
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
    from .capture.masks import natural_key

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
    from .capture.cli import _capture
    from .capture.cli import add_parser as add_capture_parser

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


# --- one task -------------------------------------------------------------------------------------


def _done(item: Item, report: dict, status: str, seconds: float | None) -> ItemResult:
    counts = report.get("counts") or {}
    n = report.get("n_frames")
    measured = counts.get("measured", 0) if n is not None else None
    return ItemResult(
        item.name, str(item.input), str(item.folder), status, n, measured,
        None if n is None else n - measured, seconds, report.get("error"),
    )  # fmt: skip


def _record_failure(item: Item, options: RunOptions, exc: BaseException, messages: list[str], t0: float) -> None:
    """Write the item's error report, unless ``run_file`` already wrote this very failure."""
    from .io.report import build_report, read_report, write_report

    try:
        old = read_report(item.report)
        if old.get("status") == "failed" and old.get("error") == str(exc) and old.get("created"):
            return
    except NssjaxError:
        pass
    extra = {"item": item.name}
    if not isinstance(exc, NssjaxError):  # not one nssjax explains: keep where it came from
        extra["traceback"] = traceback.format_exception(exc)
    rep = build_report(None, input=item.input, options=options, messages=messages, error=exc,
                       timings={"total": time.perf_counter() - t0}, extra=extra)  # fmt: skip
    try:
        item.folder.mkdir(parents=True, exist_ok=True)
        write_report(item.report, rep)
    except (NssjaxError, OSError):  # the folder cannot be written: the batch's result still says it
        pass


def run_item(
    item: Item,
    options: RunOptions | None = None,
    formats: Sequence[str] = DEFAULT_FORMATS,
    capture: CaptureOptions | None = None,
    cache: bool = True,
) -> ItemResult:
    """One batch task (it runs on a worker): capture a recording, run ``run_file`` into the item's
    folder; never raises for the item's own failure (the result and the folder's report say it)."""
    from .cache import enable_compilation_cache
    from .io.report import read_report, report_complete
    from .runner import run_file

    t0 = time.perf_counter()
    enable_compilation_cache(enabled=cache)
    options = dataclasses.replace(options or RunOptions(), report=item.report, figures=None, overlay=None)
    if report_complete(item.report):
        return _done(item, read_report(item.report), "skipped", None)
    messages: list[str] = []
    try:
        if item.kind is None:
            if not item.input.exists():
                raise InvalidInputError(f"input {item.input} does not exist")
            raise InvalidInputError(
                f"input {item.input} is not a volume file (.npz, .npy), a folder of frame files or a recording "
                "folder (a calibration file and one video per camera)"
            )
        item.folder.mkdir(parents=True, exist_ok=True)
        source = item.input
        if item.kind == "recording":
            source = capture_recording(item.input, item.folder / CAPTURED_NAME, capture or CaptureOptions())
        outputs = [item.folder / f"{item.name}.{f}" for f in formats]
        report = run_file(source, outputs, options, progress=False, say=messages.append)
        return _done(item, report, "ok", time.perf_counter() - t0)
    except Exception as exc:  # the item fails, the batch goes on: every error is recorded in its folder
        _record_failure(item, options, exc, messages, t0)
        err = str(exc) if isinstance(exc, NssjaxError) else f"{type(exc).__name__}: {exc}"
        return ItemResult(item.name, str(item.input), str(item.folder), "failed", seconds=time.perf_counter() - t0,
                          error=err)  # fmt: skip


# --- the cluster ----------------------------------------------------------------------------------


def _cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def pin_process(cpus: set[int]) -> None:
    """Pin every thread of this process (and so the threads it starts later) to ``cpus``."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile
            pass


def _pin_plugin(cores: list[int]):
    from distributed.diagnostics.plugin import WorkerPlugin

    class PinToCore(WorkerPlugin):
        """Worker ``i`` of a LocalCluster (named 0, 1, ...) on core ``cores[i % len(cores)]``."""

        name = "nssjax-pin-to-core"

        def __init__(self, cores: list[int]):
            self.cores = list(cores)

        def setup(self, worker) -> None:
            if not hasattr(os, "sched_setaffinity"):
                return
            try:
                i = int(worker.name)
            except (TypeError, ValueError):
                return
            pin_process({self.cores[i % len(self.cores)]})

    return PinToCore(cores)


def _local_client(jobs: int):
    import logging

    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
            silence_logs=logging.ERROR,
        )  # fmt: skip
    client = Client(cluster)
    if hasattr(os, "sched_setaffinity"):
        client.register_plugin(_pin_plugin(_cores()))
    return client, cluster


def _import_distributed():
    try:
        import distributed
    except ImportError as exc:
        raise NssjaxError(
            "nssjax batch needs Dask distributed: pip install 'nssjax[batch]' (or dask[distributed])"
        ) from exc
    return distributed


def run_many(
    inputs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    options: RunOptions | None = None,
    *,
    formats: Sequence[str] = DEFAULT_FORMATS,
    capture: CaptureOptions | None = None,
    jobs: int | None = None,
    client=None,
    scheduler: str | None = None,
    cache: bool = True,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
) -> BatchResult:
    """Run every input (see the module docstring) into ``out_dir/<item>/``, one Dask task each.

    ``client`` (a ``distributed.Client``) or ``scheduler`` (its address) runs the tasks on an
    existing cluster; otherwise a LocalCluster of ``jobs`` pinned single-threaded worker processes
    (default one per core) is started and closed. Items with a complete report are skipped. Returns
    every item's result; failures do not raise (``BatchResult.failures``).
    """
    t0 = time.perf_counter()
    options = options or RunOptions()
    if not isinstance(options, RunOptions):
        raise InvalidInputError(f"options must be a nssjax.runner.RunOptions, got {type(options).__name__}")
    formats = tuple(f.lower().lstrip(".") for f in formats)
    if not formats:
        raise InvalidInputError("formats: give at least one output format, e.g. bvh")
    from .io.outputs import OUTPUT_FORMATS

    bad = [f for f in formats if f".{f}" not in OUTPUT_FORMATS]
    if bad or len(set(formats)) != len(formats):
        raise InvalidInputError(
            f"formats must be distinct, among {', '.join(e.lstrip('.') for e in OUTPUT_FORMATS)}; "
            f"got {', '.join(formats)}"
        )
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise InvalidInputError(f"jobs (--jobs) must be a whole number of workers >= 1, got {jobs!r}")
    if client is not None and scheduler is not None:
        raise InvalidInputError("give client or scheduler, not both")
    items = find_items(inputs, out_dir)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    from .io.report import read_report, report_complete

    results: dict[str, ItemResult] = {}
    todo = []
    for it in items:
        if report_complete(it.report):
            results[it.name] = _done(it, read_report(it.report), "skipped", None)
            if say is not None:
                say(f"{it.name}: finished before, skipped")
        else:
            todo.append(it)
    if todo:
        _import_distributed()
        own = cluster = None
        if client is None:
            if scheduler is not None:
                from distributed import Client

                try:
                    client = own = Client(scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise NssjaxError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from exc
            else:
                client, cluster = _local_client(min(jobs or len(_cores()), len(todo)))
                own = client
        try:
            results.update(_submit(client, todo, options, formats, capture, cache, progress, say))
        finally:
            if own is not None:
                own.close()
            if cluster is not None:
                cluster.close()
    return BatchResult(tuple(results[it.name] for it in items), time.perf_counter() - t0)


def _submit(client, todo, options, formats, capture, cache, progress, say) -> dict[str, ItemResult]:
    from distributed import as_completed

    from ._progress import progress as bar

    # largest first: submitted in that order and with that priority (Dask runs higher priorities first)
    order = sorted(todo, key=input_bytes, reverse=True)
    futures = {
        client.submit(run_item, it, options, formats, capture, cache, key=f"nssjax-batch-{it.name}-{time.time_ns()}",
                      pure=False, priority=len(order) - rank): it
        for rank, it in enumerate(order)
    }  # fmt: skip
    out: dict[str, ItemResult] = {}
    try:
        for fut in bar(as_completed(futures), total=len(futures), label="batch", enabled=progress):
            it = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # the worker died (out of memory, a crash): the item failed
                _record_failure(it, options, exc, [], time.perf_counter())
                res = ItemResult(it.name, str(it.input), str(it.folder), "failed", error=f"{type(exc).__name__}: {exc}")
            out[it.name] = res
            if say is not None:
                say(_line(res))
    except BaseException:
        client.cancel(list(futures))
        raise
    return out


def _line(r: ItemResult) -> str:
    if r.status == "failed":
        return f"{r.name}: failed: {r.error}"
    return f"{r.name}: {r.frames} frames, {r.measured} measured, {r.filled} filled, {r.seconds or 0:.1f} s"


# --- the command line -----------------------------------------------------------------------------


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``batch`` sub-command on an ``argparse`` sub-parsers object."""
    from .refine.config import SOLVERS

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
    config = sequence = refine = None
    if args.config is not None:
        from .settings_file import load_settings

        settings = load_settings(args.config)
        config, sequence, refine = settings.pipeline, settings.sequence, settings.refine
    if args.refine is not None:
        refine = args.refine if refine is None else dataclasses.replace(refine, solver=args.refine)
    return RunOptions(
        fps=args.fps, voxel_mm=args.voxel_mm, cutoff_hz=args.cutoff_hz, refine=refine, units=args.units, up=args.up,
        channel_order=args.channel_order, ghosts=not args.no_ghosts, config=config, sequence=sequence,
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
