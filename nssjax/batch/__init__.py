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

The modules: ``items`` (the items of a batch, a recording's capture), ``task`` (one item run on a worker),
``cluster`` (:func:`run_many` on Dask, pinned workers) and ``cli`` (``nssjax batch``).
"""

# Every name nssjax.batch held before its split stays importable from it, the private ones included (tests use
# _rig_file, _videos, _mask_folders; experiments/bench_batch.py _local_client): not all are in __all__.
# ruff: noqa: F401

from .cli import _options, add_parser, main
from .cluster import (
    BatchResult,
    _cores,
    _import_distributed,
    _line,
    _local_client,
    _pin_plugin,
    _submit,
    pin_process,
    run_many,
)
from .items import (
    CAPTURED_NAME,
    DEFAULT_FORMATS,
    REPORT_NAME,
    VIDEO_SUFFIXES,
    VOLUME_SUFFIXES,
    CaptureOptions,
    Item,
    _kind,
    _mask_folders,
    _names,
    _natural,
    _rig_file,
    _stem,
    _videos,
    capture_recording,
    find_items,
    input_bytes,
)
from .task import ItemResult, _done, _record_failure, run_item

__all__ = ["CaptureOptions", "Item", "ItemResult", "BatchResult", "find_items", "input_bytes", "run_item",
           "run_many", "add_parser", "main"]  # fmt: skip
