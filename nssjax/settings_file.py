"""Settings files: every settings object of nssjax as one TOML file.

A file holds up to three tables, each mapped field by field onto one settings object (nested
settings objects are sub-tables)::

    [pipeline]          nssjax.config.Config           (the whole run: per-frame neighbourhood, Isomap, ...)
    [pipeline.nss]      nssjax.skeleton.nss.NSSConfig  (the nonlinear spherical shells)
    [pipeline.posture]  nssjax.config.PostureConfig    (the posture stage)
    [pipeline.sequence] nssjax.sequence.SequenceConfig (the sequence pass)
    [pipeline.refine]   nssjax.refine.RefineConfig     (absent: no refinement; sub-tables problem,
                                                         solver, sampling)
    [capture]           CaptureSettings                (nssjax capture; sub-tables carve,
                                                         silhouettes, plate_free)
    [simulate]          nssjax.sim.mjcf.SimSettings    (nssjax simulate)

The refinement's solver, an object in Python, is in a file a table of its name (one of
``nssjax.refine.SOLVERS``) and tolerances (``[pipeline.refine.solver]`` ``name = "dogleg"``, ``rtol``,
``atol``; ``lbfgsb``: ``tol``), or just the name (``solver = "dogleg"``, default tolerances).

Keys left out keep their defaults. A setting that may be unset (Python ``None``) takes the
string ``"none"``. Every key and value is checked against the dataclass's fields: an unknown
key, or a value of the wrong type, is an :class:`~nssjax.errors.InvalidInputError` that names the
table, the key and what is expected; the settings objects then validate their ranges as they do
in Python. ``nssjax config`` prints :func:`dump_defaults`, the defaults with a comment per
setting, which loads back to ``Settings()``.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import os
import re
import textwrap
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from .capture.carving import CarveSettings
from .capture.plate_free import PlateFreeSettings
from .capture.rig_toml import _toml_str
from .capture.silhouettes import SilhouetteSettings
from .config import Config
from .constraints import Integer, Real, validate
from .errors import DataNotFoundError, InvalidInputError
from .refine import RefineConfig
from .refine.config import SOLVERS, Solver, same_solver, solver_named, solver_settings
from .sim.mjcf import SimSettings
from .skeleton.nss import NSSConfig

__all__ = ["CaptureSettings", "Settings", "load_settings", "dump_defaults", "to_toml"]

NONE = "none"  # the file's spelling of an unset (None) setting

# what the settings classes' own docstrings leave unsaid (read from the code that uses them)
_NOTES = {
    (SilhouetteSettings, "method"): '"median", "mog2" or "knn" (see the background models above).',
    (SilhouetteSettings, "shadow_hue"): "a shadow's hue differs from the background's by at most this.",
    (SilhouetteSettings, "shadow_saturation"): "a shadow's saturation differs from the background's by at most this.",
    (SilhouetteSettings, "keep_largest"): "keep only the largest connected component of each mask.",
    (PlateFreeSettings, "voxel_mm"): "voxel edge in mm of the carving that checks the masks across cameras.",
    (PlateFreeSettings, "tolerance"): "the GrabCut rounds stop when the masks change by less than this fraction.",
    (PlateFreeSettings, "value_threshold"): (
        "a pixel is foreground when its brightness differs from the background's by more than this, "
        "unless it is a shadow (capture.pixel_foreground._foreground)."
    ),
    (PlateFreeSettings, "shadow_ratio"): (
        "a pixel whose brightness is this fraction of the background's (low, high), its colour distortion at most "
        "shadow_chroma, is a shadow, not foreground."
    ),
    (PlateFreeSettings, "blur_px"): "blur (pixels at the working resolution) of the frames before comparing colours.",
    (PlateFreeSettings, "shadow_chroma"): "a shadow's colour distortion is at most this.",
    (PlateFreeSettings, "kernel_px"): "kernel of the masks' morphological cleaning (0: none).",
    (PlateFreeSettings, "min_area_frac"): "mask components smaller than this fraction of the image are dropped.",
    (PlateFreeSettings, "hole_area_frac"): "holes smaller than this fraction of the image are filled.",
    (PlateFreeSettings, "far_rank"): "see far_fraction and far_threshold: all but far_rank - 1 far frames must differ.",
    (PlateFreeSettings, "grabcut_iterations"): "iterations of each cv2.grabCut call.",
    (SimSettings, "timestep"): "physics time step in s.",
    (SimSettings, "density"): "density of the body's capsules in kg/m^3.",
    (SimSettings, "damping_ratio"): "damping ratio of each hinge's PD controller (1: critical).",
}


@dataclass(frozen=True)
class CaptureSettings:
    """Settings of ``nssjax capture`` (its command-line options override them).

    Args:
        voxel_mm: voxel edge of the carving grid in mm (the paper: 50).
        bounds_frames: frames whose silhouettes find the capture volume when no bounds are given.
        background_frames: empty-scene frames that teach the background model (``--background``).
        plate_free_frames: frames spread over the whole video that teach the plate-free method the
            background, besides the selected ones.
        k: silhouettes that must contain a voxel (``"none"``: every camera that sees it).
        min_views: cameras that must see a voxel for it to be occupied at all (``"none"``: all but
            one, at least 2).
        silhouettes: the background-subtraction settings (``--background``).
        plate_free: the plate-free method's settings (neither ``--masks`` nor ``--background``).
    """

    voxel_mm: float = 50.0
    bounds_frames: int = 5
    background_frames: int = 25
    plate_free_frames: int = 30
    k: int | None = None
    min_views: int | None = None
    silhouettes: SilhouetteSettings = field(default_factory=SilhouetteSettings)
    plate_free: PlateFreeSettings = field(default_factory=PlateFreeSettings)

    _constraints = {
        "voxel_mm": Real(0.0, lo_open=True),
        "bounds_frames": Integer(1, whole_floats=True),
        "background_frames": Integer(1, whole_floats=True),
        "plate_free_frames": Integer(0, whole_floats=True),
        "k": Integer(1, none=True, whole_floats=True),  # None ("none"): every camera that sees the voxel
        "min_views": Integer(1, none=True, whole_floats=True),  # None ("none"): all but one
    }

    def __post_init__(self):
        validate(self, qualified=False)  # capture.cli reads the field from the message's first word

    def carve_settings(self, n_cameras: int) -> CarveSettings:
        """The carving settings for a rig of ``n_cameras``."""
        views = self.min_views if self.min_views is not None else max(2, n_cameras - 1)
        return CarveSettings(k=self.k, min_views=views)


@dataclass(frozen=True)
class Settings:
    """Every settings object one file can hold.

    Args:
        pipeline: the run (``nssjax.run``, ``nssjax.run_sequence``): ``pipeline.nss`` and
            ``pipeline.posture`` per frame, ``pipeline.sequence`` the sequence pass,
            ``pipeline.refine`` the refinement (None, the table absent: none).
        capture: ``nssjax capture``.
        simulate: ``nssjax simulate``.
    """

    pipeline: Config = field(default_factory=Config)
    capture: CaptureSettings = field(default_factory=CaptureSettings)
    simulate: SimSettings = field(default_factory=SimSettings)


# names the annotations use under TYPE_CHECKING only
_LOCALNS = {"RefineConfig": RefineConfig, "NSSConfig": NSSConfig}


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls, localns=_LOCALNS)


def _options(tp) -> tuple:
    """The members of a union (``X | Y`` or ``Optional``), else ``(tp,)``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return (tp,)


def _describe(tp) -> str:
    """A type in words, for error messages."""
    if tp == Solver:
        return f"a solver's name (one of {', '.join(SOLVERS)}) or a table of its name and tolerances"
    opts = _options(tp)
    if len(opts) > 1:
        words = [_describe(o) for o in opts if o is not type(None)]
        if type(None) in opts:
            words.append(f'"{NONE}"')
        return " or ".join(words)
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(_value(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"an array of {_describe(args[0])}s"
        return f"an array of {len(args)} ({', '.join(_describe(a) for a in args)})"
    if dataclasses.is_dataclass(tp):
        return f"a table of {tp.__name__} settings"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


class _Mismatch(Exception):
    """A value that does not fit a type (caught and turned into the caller's message)."""


_SOLVER_KEYS = {"name": str, "rtol": float, "atol": float, "tol": float}
_SOLVER_DOCS = {
    "name": f"the solver, one of {', '.join(SOLVERS)}.",
    "rtol": "relative tolerance of lm, gauss_newton, dogleg (optimistix's meaning).",
    "atol": "absolute tolerance of lm, gauss_newton, dogleg (optimistix's meaning).",
    "tol": "lbfgsb's gradient tolerance.",
}


def _solver(value, where: str):
    """The solver of a name or a ``[...solver]`` table (``name``, ``rtol``, ``atol``; ``lbfgsb``: ``tol``)."""
    if isinstance(value, str):
        if value not in SOLVERS:
            raise _Mismatch
        return solver_named(value)
    if not isinstance(value, dict):
        raise _Mismatch
    unknown = [k for k in value if k not in _SOLVER_KEYS]
    if unknown:
        raise InvalidInputError(
            f"unknown key {unknown[0]!r} in table [{where}] (the solver); the valid keys are: {', '.join(_SOLVER_KEYS)}"
        )
    table = {k: _convert(v, _SOLVER_KEYS[k], f"{where}.{k}") for k, v in value.items()}
    name = table.pop("name", "lm")
    wrong = [k for k in table if (k == "tol") != (name == "lbfgsb")]
    if wrong:
        raise InvalidInputError(f"[{where}] {wrong[0]}: not a setting of the {name} solver")
    if "tol" in table:
        table["atol"] = table.pop("tol")
    try:
        return solver_named(name, **table)
    except InvalidInputError as exc:
        raise InvalidInputError(f"[{where}] {exc}") from None


def _convert(value, tp, where: str):
    """``value`` (as tomllib reads it) as an instance of annotation ``tp``."""
    if tp == Solver:
        return _solver(value, where)
    opts = _options(tp)
    if len(opts) > 1:
        if value == NONE and type(None) in opts and not any(_accepts_none_string(o) for o in opts):
            return None
        for o in opts:
            if o is type(None):
                continue
            try:
                return _convert(value, o, where)
            except _Mismatch:
                continue
        raise _Mismatch
    origin = typing.get_origin(tp)
    if origin is Literal:
        if value in typing.get_args(tp) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise _Mismatch
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], where) for v in value)
        if len(value) != len(args):
            raise _Mismatch
        return tuple(_convert(v, a, where) for v, a in zip(value, args, strict=True))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _Mismatch
        return _build(tp, value, where)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch
    if tp is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    raise _Mismatch  # a type no TOML value maps onto


def _accepts_none_string(tp) -> bool:
    return tp is str or (typing.get_origin(tp) is Literal and NONE in typing.get_args(tp))


_MOVED = ("sequence", "refine")  # top-level tables of older files, now in [pipeline]


def _build(cls, table: dict, where: str):
    """An instance of dataclass ``cls`` from a TOML table (keys left out keep their defaults)."""
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in table if k not in names]
    if unknown:
        place = f"table [{where}] ({cls.__name__})" if where else "the file's top level (tables)"
        moved = f" ([{unknown[0]}] is now [pipeline.{unknown[0]}])" if not where and unknown[0] in _MOVED else ""
        raise InvalidInputError(
            f"unknown key {unknown[0]!r} in {place}; the valid keys are: {', '.join(names)}{moved}"
        )
    kwargs = {}
    for key, value in table.items():
        try:
            kwargs[key] = _convert(value, hints[key], f"{where}.{key}" if where else key)
        except _Mismatch:
            name = f"[{where}] {key}" if where else key
            raise InvalidInputError(
                f"{name}: expected {_describe(hints[key])}, got {value!r} ({_toml_type(value)})"
            ) from None
    try:
        return cls(**kwargs)
    except InvalidInputError as exc:
        if str(exc).startswith("[") or not where:
            raise
        raise InvalidInputError(f"[{where}] {exc}") from exc


def _toml_type(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "a table"
    names = {int: "an integer", float: "a float", str: "a string", list: "an array"}
    return names.get(type(value), type(value).__name__)


def settings_from_dict(data: dict, *, source: str = "settings") -> Settings:
    """:class:`Settings` from a dictionary shaped like the file (``tomllib``'s result)."""
    try:
        return _build(Settings, data, "")
    except InvalidInputError as exc:
        raise InvalidInputError(f"{source}: {exc}") from None


def load_settings(path: str | os.PathLike) -> Settings:
    """Read a TOML settings file (see the module docstring).

    Raises:
        DataNotFoundError: the file does not exist.
        InvalidInputError: it is not TOML, has an unknown key, a value of the wrong type or out of
            range (the message names the file, the table and the key).
    """
    p = Path(path)
    if not p.is_file():
        raise DataNotFoundError(f"settings file {p} does not exist (`nssjax config -o {p.name}` writes the defaults)")
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{p} is not a valid TOML file: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"cannot read settings file {p}: {exc}") from None
    return settings_from_dict(data, source=str(p))


# -- writing -------------------------------------------------------------------------------


def _docs(cls) -> dict[str, str]:
    """One line of documentation per field of ``cls``: its entry in the class docstring's
    ``Args:`` section, else ``name: text`` / ````name``: text`` in the docstring, else the
    comment on the field's line in the source."""
    docs: dict[str, str] = {}
    doc = inspect.getdoc(cls) or ""
    if doc.startswith(cls.__name__ + "("):
        doc = ""
    names = [f.name for f in dataclasses.fields(cls)]
    lines = doc.splitlines()
    if "Args:" in lines:
        entry: list[str] | None = None
        for line in lines[lines.index("Args:") + 1 :]:
            if line.strip() == "" or not line.startswith(" "):
                if line.strip() and not line.startswith(" "):
                    break
                continue
            m = re.match(r"^ {4}([\w, ]+):\s*(.*)$", line)
            if m and all(n.strip() in names for n in m.group(1).split(",")):
                entry = [m.group(2)]
                for n in m.group(1).split(","):
                    docs[n.strip()] = entry  # type: ignore[assignment]
            elif entry is not None:
                entry.append(line.strip())
        docs = {k: " ".join(v) for k, v in docs.items()}  # type: ignore[arg-type]
    for n in names:
        if n not in docs:
            m = re.search(rf"``{n}``: ([^;]*)", doc)
            if m:
                docs[n] = m.group(1).strip().rstrip(".") + "."
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        source = ""
    if source:
        tree = ast.parse(source)
        src_lines = source.splitlines()
        for node in ast.walk(tree):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.target.id in names:
                line = src_lines[node.end_lineno - 1]
                if "#" in line and node.target.id not in docs:
                    docs[node.target.id] = line.split("#", 1)[1].strip()
    for (c, n), note in _NOTES.items():
        if c is cls and len(docs.get(n, "")) < 8:  # none, or a bare unit
            docs[n] = note
    module_doc = " ".join((doc + " " + (inspect.getdoc(inspect.getmodule(cls)) or "")).split())
    for n in names:
        if not docs.get(n) and f"``{n}``" in module_doc:
            # the module docstring's sentence (or clause) that names the setting
            clause = next(c for c in re.split(r"(?<=[.;])\s+|\s+-\s+", module_doc) if f"``{n}``" in c)
            docs[n] = clause if len(clause) <= 240 else clause[:237].rsplit(" ", 1)[0] + " ..."
    return docs


def _value(v) -> str:
    """``v`` as a TOML value."""
    if v is None:
        return f'"{NONE}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise InvalidInputError(f"a setting of type {type(v).__name__} ({v!r}) has no TOML form")


def _comment(text: str, prefix: str = "# ") -> list[str]:
    return textwrap.wrap(text, width=100, initial_indent=prefix, subsequent_indent=prefix) or [prefix.rstrip()]


def _summary(cls) -> str:
    doc = inspect.getdoc(cls) or ""
    if not doc or doc.startswith(cls.__name__ + "("):  # the dataclass's generated signature
        doc = inspect.getdoc(inspect.getmodule(cls)) or cls.__name__
    return " ".join(doc.split("\n\n")[0].split())


def _table(obj, name: str, out: list[str], *, commented: bool = False) -> None:
    """Append table ``[name]`` for dataclass instance ``obj`` (sub-tables after its keys)."""
    cls = type(obj)
    docs = _docs(cls)
    hints = _hints(cls)
    c = "# " if commented else ""
    out.append("")
    out += _comment(f"{cls.__module__}.{cls.__qualname__}: {_summary(cls)}")
    out.append(f"{c}[{name}]")
    nested = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v) or _absent(f, v, hints[f.name]):  # a solver too: its name and tolerances
            nested.append(f)
            continue
        note = docs.get(f.name, "")
        extra = []
        tp = hints[f.name]
        if any(dataclasses.is_dataclass(o) for o in _options(tp)):
            inner = [o for o in _options(tp) if dataclasses.is_dataclass(o)][0]
            extra.append(f"Also accepts a table [{name}.{f.name}] of {inner.__name__} settings.")
        out += _comment(" ".join([f"{f.name} ({_describe(tp)}):", note, *extra]).strip())
        out.append(f"{c}{f.name} = {_value(v)}")
    for f in nested:
        v = getattr(obj, f.name)
        if hints[f.name] == Solver:
            _solver_table(v, f"{name}.{f.name}", docs.get(f.name, ""), out, c)
        elif v is None:  # the table left out: its defaults, commented
            inner = next(o for o in _options(hints[f.name]) if dataclasses.is_dataclass(o))
            out.append("")
            out += _comment(f"[{name}.{f.name}] is absent: {docs.get(f.name, '')} Uncomment the table to set it.")
            _table(inner(), f"{name}.{f.name}", out, commented=True)
        else:
            _table(v, f"{name}.{f.name}", out, commented=commented)


def _absent(f: dataclasses.Field, value, tp) -> bool:
    """A settings object unset (None) where that is the default: the file leaves its table out
    (``Config.refine``); ``"none"`` where the default is another (``SequenceConfig.fit_filled``)."""
    return value is None and f.default is None and any(dataclasses.is_dataclass(o) for o in _options(tp))


def _solver_table(solver, name: str, doc: str, out: list[str], c: str) -> None:
    """Append table ``[name]`` for a refinement solver (``solver_settings``)."""
    table = solver_settings(solver)
    tolerances = (table.get("rtol", 1e-6), table.get("atol", table.get("tol", 1e-6)))
    if table["name"] not in SOLVERS or not same_solver(solver_named(table["name"], *tolerances), solver):
        raise InvalidInputError(
            f"[{name}]: a solver of type {type(solver).__name__} has no TOML form; a settings file takes one of "
            f"{', '.join(SOLVERS)} with its tolerances"
        )
    out.append("")
    out += _comment(f"{name}: {doc}")
    out.append(f"{c}[{name}]")
    for k, v in table.items():
        out += _comment(f"{k} ({_describe(_SOLVER_KEYS[k])}): {_SOLVER_DOCS[k]}")
        out.append(f"{c}{k} = {_value(v)}")


def to_toml(settings: Settings) -> str:
    """``settings`` as a settings file (with a comment per setting) that :func:`load_settings`
    reads back to the same objects."""
    out = _comment(
        "nssjax settings. Keys left out keep their defaults; a setting that may be unset takes the string "
        f'"{NONE}". Command-line options override this file. Read with `--config FILE.toml`.'
    )
    for f in dataclasses.fields(Settings):
        _table(getattr(settings, f.name), f.name, out)
    return "\n".join(out).lstrip("\n") + "\n"


def dump_defaults() -> str:
    """The default settings as a commented TOML file (what ``nssjax config`` prints)."""
    return to_toml(Settings())
