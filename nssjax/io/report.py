"""The run report (``report.json``): what one ``nssjax run`` read, did, found and wrote.

A JSON object (strict JSON: no NaN; a missing number is ``null``) with the keys:

- ``format`` (:data:`REPORT_FORMAT`), ``status`` (``"ok"`` or ``"failed"``), ``error`` (the message of a
  failed run, else null), ``created`` (UTC, ISO 8601);
- ``input``: the path, its kind (file / folder), size, SHA-256 (a folder: of its frame files' names and
  contents, in the order they are read);
- ``outputs``: per file written its path, format (the extension), bytes and SHA-256;
- ``summary`` (:meth:`nssjax.Motion.summary`), ``n_frames``, ``fps``, ``counts`` (frames per fill kind),
  ``own_posture`` (frames posed from a posture of their own: ``Motion.own_posture``);
- ``frames``: per frame ``index``, ``status`` (NSS's ``nssjax.Status`` name), ``fill`` (``measured``,
  ``interpolated``, ``held``, ``fitted``), ``own_posture``, ``reason`` (why it was filled; null when measured),
  ``n_limbs`` (of its skeleton curve), ``voxels`` (occupied), ``warnings`` (NSS's, for that frame);
- ``warnings`` (the sequence's) and ``messages`` (every diagnostic line the run printed);
- ``settings``: the run's options and every field of the settings objects it ran with
  (``config``: ``nssjax.Config`` with its ``NSSConfig``; ``sequence``: ``SequenceConfig``; ``refine``:
  ``RefineConfig`` or null, its ``solver`` as ``{"name", "rtol", "atol"}`` (``lbfgsb``: ``tol``);
  ``fill_fit``: the ``RefineConfig`` of the filled frames' fits or null);
- ``versions``: nssjax, JAX, jaxlib, NumPy, Python; ``device``: JAX's backend, device kind and count,
  the platform;
- ``timings``: seconds per stage of the run (``load``, ``sequence``, ``write``, ``figures``,
  ``overlay``, ``total``), of the sequence pass (``sequence_pass``: ``Motion.timings``) and of the
  per-frame pipeline summed over the frames (``frames``: ``Result.timings``).

``write_report`` writes it atomically; ``report_complete`` says whether a report records a finished
run whose outputs are all still there (a batch skips such an item).
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import hashlib
import json
import math
import os
import platform
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from .atomic import atomic_open

__all__ = ["REPORT_FORMAT", "build_report", "jsonable", "read_report", "report_complete", "write_report"]

REPORT_FORMAT = "nssjax-run-report/1"


def jsonable(value):
    """``value`` as plain JSON data: dataclasses as dicts of every field, enums by name, paths as
    strings, tuples and arrays as lists, non-finite numbers as None."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, str) or value is None:
        return value
    if isinstance(value, os.PathLike):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in value]
    if isinstance(value, BaseException):
        return f"{type(value).__name__}: {value}"
    return repr(value)


def _sha256(paths: Sequence[Path], names: bool = False) -> str:
    h = hashlib.sha256()
    for p in paths:
        if names:
            h.update(p.name.encode("utf-8") + b"\0")
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def _input(path: Path) -> dict:
    from ..capture.masks import natural_key

    p = Path(path)
    if p.is_dir():
        files = sorted(
            (f for f in p.iterdir() if f.suffix in (".npz", ".npy") and not f.name.startswith(".")),
            key=lambda f: natural_key(f.name),
        )
        return {
            "path": str(p.resolve()), "kind": "folder", "files": len(files),
            "bytes": sum(f.stat().st_size for f in files), "sha256": _sha256(files, names=True),
        }  # fmt: skip
    if p.is_file():
        return {"path": str(p.resolve()), "kind": "file", "bytes": p.stat().st_size, "sha256": _sha256([p])}
    return {"path": str(p), "kind": "missing"}


def _output(path: Path) -> dict:
    p = Path(path)
    return {"path": str(p.resolve()), "format": p.suffix.lower().lstrip("."), "bytes": p.stat().st_size,
            "sha256": _sha256([p])}  # fmt: skip


def _versions() -> dict:
    import jax

    from .. import __version__

    try:
        import jaxlib

        jaxlib_version = jaxlib.__version__
    except (ImportError, AttributeError):
        jaxlib_version = None
    return {
        "nssjax": __version__, "jax": jax.__version__, "jaxlib": jaxlib_version, "numpy": np.__version__,
        "python": platform.python_version(),
    }  # fmt: skip


def _device() -> dict:
    import jax

    devices = jax.devices()
    return {
        "backend": jax.default_backend(), "device_kind": devices[0].device_kind if devices else None,
        "device_count": len(devices), "platform": platform.platform(), "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }  # fmt: skip


def _frame_timings(results) -> dict[str, float]:
    out: dict[str, float] = {}
    for r in results or ():
        for k, v in dict(r.timings).items():
            out[k] = out.get(k, 0.0) + float(v)
    return out


def _frames(motion, volumes) -> list[dict]:
    results = motion.results
    rows = []
    for t in range(motion.n_frames):
        r = results[t] if results is not None else None
        rows.append({
            "index": t,
            "status": None if r is None else r.status.name,
            "fill": motion.fill[t].name.lower(),
            "own_posture": bool(motion.own_posture[t]),
            "reason": motion.reasons[t],
            "n_limbs": None if r is None else int(r.n_limbs),
            "voxels": None if volumes is None else int(volumes[t].n_occupied),
            "warnings": [] if r is None else list(r.warnings),
        })  # fmt: skip
    return rows


def _subjects(subjects, outputs) -> list[dict]:
    rows = []
    for i, m in enumerate(subjects.motions):
        f = [int(t) for t in subjects.frames[i]]
        row = {
            "subject": i, "track": int(subjects.ids[i]), "n_frames": len(f), "input_frames": f,
            "joined_frames": [t for t, j in zip(f, subjects.joined[i], strict=True) if j],
            "returns": int(subjects.returns[i]), "outputs": [str(p) for p in (outputs[i] if i < len(outputs) else ())],
            "ok": bool(getattr(m, "ok", True)), "summary": m.summary(), "warnings": list(m.warnings),
        }  # fmt: skip
        if row["ok"]:
            counts: dict[str, int] = {}
            for fl in m.fill:
                counts[fl.name.lower()] = counts.get(fl.name.lower(), 0) + 1
            row.update(counts=counts, arm1_side=m.arm1_side, frames=_frames(m, None))
        else:
            row["error"] = m.error
        rows.append(row)
    return rows


def _settings(options, fps) -> dict:
    from ..refine.config import solver_name

    if options is None:
        return {}
    cfg = options.pipeline_config()
    seq, refine = cfg.sequence, cfg.refine
    run = {f.name: jsonable(getattr(options, f.name)) for f in dataclasses.fields(options) if f.name != "config"}
    del run["refine"]
    run["fps_used"] = jsonable(fps)
    run["refine_solver"] = None if refine is None else solver_name(refine.solver)
    seq_json = jsonable(seq)
    if dataclasses.is_dataclass(seq.fit_filled):
        seq_json["fit_filled"] = _refine_json(seq.fit_filled)
    return {
        "run": run,
        "config": {  # the per-frame settings; the sequence pass's and the refinement's below
            f.name: jsonable(getattr(cfg, f.name))
            for f in dataclasses.fields(cfg)
            if f.name not in ("sequence", "refine")
        },
        "sequence": seq_json,
        "refine": _refine_json(refine),
        "fill_fit": _refine_json(seq.fill_fit_config()),
    }


def _refine_json(cfg):
    """A ``RefineConfig`` (or None) as JSON data, its solver as its name and tolerances
    (``refine.config.solver_settings``), not the optimistix object's internals."""
    if cfg is None:
        return None
    from ..refine.config import solver_settings

    return {**jsonable(cfg), "solver": solver_settings(cfg.solver)}


def build_report(
    motion=None,
    *,
    input: Path,
    outputs: Sequence[Path] = (),
    volumes: Sequence | None = None,
    options=None,
    fps: float | None = None,
    timings: Mapping[str, float] | None = None,
    messages: Sequence[str] = (),
    error: BaseException | str | None = None,
    extra: Mapping | None = None,
    subjects=None,
    subject_outputs: Sequence[Sequence[Path]] = (),
) -> dict:
    """The report of one run (the module docstring) as a dict of plain JSON data.

    ``motion`` is the run's :class:`nssjax.Motion` (None when the run failed before it had one),
    ``volumes`` its frames, ``options`` its :class:`nssjax.runner.RunOptions`, ``timings`` seconds per
    stage of the run, ``messages`` its diagnostic lines, ``error`` what made it fail (None: it did
    not), ``extra`` more keys (``figures``, ``overlays``: the files written). ``subjects`` (a run with
    several subjects: ``nssjax.sequence.subjects.Subjects``, with ``subject_outputs`` the files of each)
    lists the subjects under ``"subjects"``, each with its frames and fill like a one-subject report.
    """
    status = "ok" if error is None and (motion is not None or subjects is not None) else "failed"
    report: dict = {
        "format": REPORT_FORMAT,
        "status": status,
        "error": None if error is None else str(error),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "input": _input(Path(input)),
        "outputs": [_output(p) for p in outputs],
    }
    if motion is not None:
        counts: dict[str, int] = {}
        for f in motion.fill:
            counts[f.name.lower()] = counts.get(f.name.lower(), 0) + 1
        report.update({
            "summary": motion.summary(), "n_frames": motion.n_frames, "fps": float(motion.fps), "counts": counts,
            "own_posture": int(motion.own_posture.sum()),
            "arm1_side": motion.arm1_side, "frames": _frames(motion, volumes), "warnings": list(motion.warnings),
        })  # fmt: skip
    else:
        report.update({"n_frames": None if volumes is None else len(volumes), "fps": jsonable(fps), "frames": [],
                       "warnings": []})  # fmt: skip
    if subjects is not None:
        report.update(summary=subjects.summary(), warnings=list(subjects.warnings),
                      subjects=_subjects(subjects, subject_outputs))  # fmt: skip
    report["messages"] = list(messages)
    report["settings"] = _settings(options, fps)
    report["versions"] = _versions()
    report["device"] = _device()
    report["timings"] = {
        **{k: float(v) for k, v in (timings or {}).items()},
        "sequence_pass": {} if motion is None else {k: float(v) for k, v in dict(motion.timings).items()},
        "frames": {} if motion is None else _frame_timings(motion.results),
    }
    report.update(dict(extra or {}))
    return jsonable(report)


def write_report(path: str | os.PathLike, report: Mapping) -> Path:
    """Write ``report`` as strict JSON (no NaN), atomically: a reader never sees half a report."""
    text = json.dumps(jsonable(report), indent=2, allow_nan=False, ensure_ascii=False)
    with atomic_open(path, "w", encoding="utf-8") as f:
        f.write(text + "\n")
    return Path(path)


def read_report(path: str | os.PathLike) -> dict:
    """A report written by :func:`write_report`; nssjax's error when it is missing, not JSON or not a report."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"run report {p} does not exist")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{p} is not a run report (not JSON: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != REPORT_FORMAT:
        raise InvalidInputError(f"{p} is not an nssjax run report (its format is not {REPORT_FORMAT!r})")
    return data


def report_complete(path: str | os.PathLike) -> bool:
    """True when ``path`` is a run report of a finished run (status ok) whose every output still
    exists with the size it was written with; False otherwise (missing, unreadable, failed, outputs gone)."""
    try:
        data = read_report(path)
    except InvalidInputError:
        return False
    if data.get("status") != "ok" or not data.get("outputs"):
        return False
    for out in data["outputs"]:
        try:
            if Path(out["path"]).stat().st_size != out["bytes"]:
                return False
        except (OSError, KeyError, TypeError):
            return False
    return True
