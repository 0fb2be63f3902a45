"""A batch on Dask distributed: :func:`run_many` hands out the items, largest input first, to a LocalCluster of
single-threaded worker processes pinned one per core (:func:`pin_process`) or to an existing cluster, and
collects every item's result in a :class:`BatchResult`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import InvalidInputError, NssjaxError
from ..runner import RunOptions
from .items import DEFAULT_FORMATS, CaptureOptions, find_items, input_bytes
from .task import ItemResult, _done, _record_failure, run_item

__all__ = ["BatchResult", "pin_process", "run_many"]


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
    """Run every input (see ``nssjax.batch``) into ``out_dir/<item>/``, one Dask task each.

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
    from ..io.outputs import OUTPUT_FORMATS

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
    from ..io.report import read_report, report_complete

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

    from .._progress import progress as bar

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
