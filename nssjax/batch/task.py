"""One task of a batch, run on a worker: :func:`run_item` captures a recording item, runs ``nssjax run``'s body
(:func:`nssjax.runner.run_file`) into the item's folder, skips an item whose report is complete and records a
failure in the folder's ``report.json``; :class:`ItemResult` says what became of the item.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import InvalidInputError, NssjaxError
from ..runner import RunOptions
from .items import CAPTURED_NAME, DEFAULT_FORMATS, CaptureOptions, Item, capture_recording

__all__ = ["ItemResult", "run_item"]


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
    from ..io.report import build_report, read_report, write_report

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
    from ..cache import enable_compilation_cache
    from ..io.report import read_report, report_complete
    from ..runner import run_file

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
