"""A standing fuzz campaign (issue 28): generated volumes, damaged and odd files, odd command
lines, interruption and determinism, each checked against invariants.

Families (``FAMILIES``; each a hypothesis strategy of plain-data *specs* and a check that runs
one spec; a spec is its own reproducer: ``check_<family>(spec)``):

- ``volume``: blobs, hollow shells, one-voxel lines, disconnected pieces, the built-in body with
  noise, random sparse grids, single voxels, slabs; voxel sizes from 1e-3 to 1e4 mm (and
  invalid ones), anisotropic voxels, origins far from zero -> ``nssjax.run(throw=False)``.
  Invariants: no exception at all (``throw=False``), curve nodes inside the bounding box of the
  occupied voxels (half a voxel of slack), finite curve, embedding and posture, the same
  result twice (every fourth case);
- ``sequence``: one to three such frames -> ``run_sequence(throw=False)``: a Motion or a
  SequenceFailure, never an exception (an InvalidInputError for an invalid fps is allowed),
  finite motion;
- ``npz`` / ``npy``: a valid file with its bytes truncated, flipped, zeroed or replaced, or
  written with odd members (dtypes, shapes, voxel sizes, origins, fps, capture records) ->
  ``load_sequence``, ``load_volume``, ``sequence_fps``, ``load_capture``;
- ``bvh``: a generated valid BVH (a random tree, channels, frames), then token edits (deleted,
  repeated, replaced by junk), a BOM, CRLF, deep chains, odd headers, bytes that are not
  UTF-8 -> ``read_bvh``; what parses must give finite forward kinematics and survive
  ``format_bvh`` -> ``parse_bvh``;
- ``toml``: a Pose2Sim TOML calibration with values, keys or lines changed -> ``read_rig``;
- ``cli``: ``nssjax.cli.main([...])`` in-process with odd inputs and options (run, synth,
  simulate, config); exit status 0/1/2/130, no traceback, no output file when it fails;
- ``interrupt``: ``python -m nssjax run`` in a subprocess, SIGINT after a random delay: no
  partial or temporary output file, no traceback;
- ``determinism``: the same volume through ``nssjax run`` twice (in-process, and in two
  subprocesses): byte-identical BVH and TRC.

Every exception that is not an ``nssjax.errors.NssjaxError`` is a *raw traceback* finding;
hypothesis shrinks each finding to its smallest spec. ``--cases N`` is the number of cases
over all families (weighted by cost), ``--time-budget`` the seconds after which every family
stops; the report (``experiments/results/fuzz.md``) gives the cases run per family, the
findings with their reproducers, and the slowest call.

    python experiments/fuzz.py --cases 10000 --seed 0 --time-budget 1200
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, Phase, assume, given, seed, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results" / "fuzz.md"


class Finding(Exception):
    """An invariant that does not hold (``kind``: raw traceback, invariant, determinism, ...)."""

    def __init__(self, kind: str, message: str):
        super().__init__(f"{kind}: {message}")
        self.kind = kind
        self.message = message


def _nssjax_error():
    from nssjax.errors import NssjaxError

    return NssjaxError


@contextlib.contextmanager
def _own_errors_only(what: str):
    """Let nssjax's own errors through (the caller decides), turn anything else into a finding."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # stray warnings are not findings here (the CI slice sees them)
            yield
    except Finding:
        raise
    except _nssjax_error():
        raise
    except Exception as exc:
        tb = traceback.format_exc(limit=-3)
        raise Finding("raw traceback", f"{what}: {type(exc).__name__}: {exc}\n{tb}") from exc


# --------------------------------------------------------------------------- volumes

VOXEL_SIZES = (1e-3, 0.05, 1.0, 10.0, 25.0, 50.0, 100.0, 200.0, 1e4)
BAD_VOXEL_SIZES = (0.0, -50.0, float("nan"), float("inf"))


@st.composite
def volume_specs(draw, max_n: int = 20, allow_bad: bool = True) -> dict:
    kinds = ["blob", "shell", "line", "pieces", "body", "random", "single", "slab", "empty"]
    spec = {
        "kind": draw(st.sampled_from(kinds)),
        "n": draw(st.integers(3, max_n)),
        "voxel": draw(st.sampled_from(VOXEL_SIZES + (BAD_VOXEL_SIZES if allow_bad else ()))),
        "aniso": draw(st.sampled_from([(1.0, 1.0, 1.0), (1.0, 2.0, 0.5), (1.0, 1.0, 3.0)])),
        "origin": draw(st.sampled_from([0.0, 123.4, -1e6, 1e7])),
        "seed": draw(st.integers(0, 2**16)),
    }
    if spec["kind"] == "body":
        spec["voxel"] = draw(st.sampled_from([50.0, 75.0, 100.0, 150.0]))
        spec["noise"] = draw(st.sampled_from([0.0, 0.02, 0.1]))
    return spec


def make_volume(spec: dict):
    """The volume a spec describes (deterministic)."""
    from nssjax.types import Volume

    rng = np.random.default_rng(spec["seed"])
    vs = np.asarray(spec["aniso"]) * spec["voxel"]
    n = spec["n"]
    kind = spec["kind"]
    if kind == "body":
        import nssjax.synth as S

        v = S.demo_volume(spec["voxel"])
        occ = v.occupancy.copy()
        if spec.get("noise"):
            flip = rng.random(occ.shape) < spec["noise"]
            occ ^= flip & np.roll(occ, 1, axis=int(rng.integers(3)))  # noise near the surface
        return Volume(occ, v.voxel_size, v.origin + spec["origin"])
    shape = (n, max(3, n - int(rng.integers(0, 3))), max(3, n - int(rng.integers(0, 3))))
    idx = np.indices(shape).transpose(1, 2, 3, 0).astype(np.float64)
    occ = np.zeros(shape, bool)
    centre = (np.asarray(shape) - 1) / 2
    if kind == "blob":
        for _ in range(int(rng.integers(1, 5))):
            c = rng.uniform(0, np.asarray(shape) - 1)
            occ |= np.linalg.norm(idx - c, axis=-1) <= rng.uniform(1.0, n / 2)
    elif kind == "shell":
        d = np.linalg.norm(idx - centre, axis=-1)
        r = (min(shape) - 1) / 2
        occ = (d <= r) & (d >= r - rng.uniform(0.8, 2.0))
    elif kind == "line":
        p = np.rint(rng.uniform(0, np.asarray(shape) - 1, size=(int(rng.integers(2, 5)), 3))).astype(int)
        for a, b in zip(p[:-1], p[1:], strict=True):
            for t in np.linspace(0, 1, 4 * n):
                q = np.rint(a + t * (b - a)).astype(int)
                occ[tuple(q)] = True
    elif kind == "pieces":
        for _ in range(int(rng.integers(2, 5))):
            lo = rng.integers(0, np.asarray(shape) - 2)
            hi = lo + rng.integers(1, 4, size=3)
            occ[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    elif kind == "random":
        occ = rng.random(shape) < rng.uniform(0.05, 0.6)
    elif kind == "single":
        occ[tuple(rng.integers(0, shape))] = True
    elif kind == "slab":
        axis = int(rng.integers(3))
        sl = [slice(None)] * 3
        sl[axis] = slice(int(shape[axis] // 2), int(shape[axis] // 2) + 1)
        occ[tuple(sl)] = True
    return Volume(occ, vs, np.full(3, spec["origin"]))


def _volume_or_none(spec: dict):
    """The spec's volume, or None where ``Volume`` refused it with nssjax's error (a bad voxel size)."""
    with _own_errors_only("Volume(...)"):
        try:
            return make_volume(spec)
        except _nssjax_error():
            return None


def _check_result(v, res) -> None:
    from nssjax.pipeline import Status

    if res.status is Status.FAILED:
        if not res.error:
            raise Finding("invariant", "a FAILED result without an error message")
        return
    curve = res.skeleton
    pts = v.points()
    half = 0.5 * np.asarray(v.voxel_size)
    slack = half + 1e-5 * np.max(np.abs(pts)) + 1e-9  # float32 curves far from the origin
    lo, hi = pts.min(axis=0) - slack, pts.max(axis=0) + slack
    nodes = np.asarray(curve.euclidean, dtype=np.float64)
    if not np.all(np.isfinite(nodes)) or not np.all(np.isfinite(np.asarray(res.embedding.coords))):
        raise Finding("invariant", "non-finite curve nodes or intrinsic coordinates")
    outside = np.any((nodes < lo) | (nodes > hi), axis=1)
    if outside.any():
        worst = float(np.max(np.maximum(lo - nodes, nodes - hi)))
        raise Finding("invariant", f"{int(outside.sum())} curve nodes outside the volume's box (by {worst:.3g} mm)")
    if res.posture is not None:
        seg = np.asarray(res.posture.segments)
        seen = np.isfinite(seg)
        if not np.all(np.isfinite(np.asarray(res.posture.global_rotations))) or not seen.any():
            raise Finding("invariant", "a posture with non-finite rotations")


def _result_key(res) -> bytes:
    if res.skeleton is None:
        return f"{res.status.name}|{res.error}".encode()
    return res.status.name.encode() + np.asarray(res.skeleton.euclidean).tobytes() + np.asarray(
        res.skeleton.parent
    ).tobytes()


def check_volume(spec: dict, repeat: bool = False) -> None:
    import nssjax

    v = _volume_or_none(spec)
    if v is None:
        return
    with _own_errors_only("nssjax.run(throw=False)"):
        try:
            res = nssjax.run(v, throw=False)
        except _nssjax_error() as exc:
            raise Finding("throw=False raised", f"{type(exc).__name__}: {exc}") from exc
        _check_result(v, res)
        if repeat:
            again = nssjax.run(v, throw=False)
            if _result_key(again) != _result_key(res):
                raise Finding("determinism", "nssjax.run gave different curves for the same volume")


@st.composite
def sequence_specs(draw) -> dict:
    frames = draw(st.lists(volume_specs(max_n=14, allow_bad=False), min_size=1, max_size=3))
    return {"frames": frames, "fps": draw(st.sampled_from([10.0, 30.0, 0.5, 1e4, -1.0, float("nan")]))}


def check_sequence(spec: dict) -> None:
    import nssjax
    from nssjax.errors import InvalidInputError
    from nssjax.sequence import SequenceFailure

    vols = [make_volume(f) for f in spec["frames"]]
    with _own_errors_only("run_sequence(throw=False)"):
        try:
            out = nssjax.run_sequence(vols, fps=spec["fps"], throw=False)
        except InvalidInputError as exc:
            if np.isfinite(spec["fps"]) and spec["fps"] > 0 and "Nyquist" not in str(exc):
                raise Finding("throw=False raised", f"InvalidInputError: {exc}") from exc
            return
        except _nssjax_error() as exc:
            raise Finding("throw=False raised", f"{type(exc).__name__}: {exc}") from exc
        if isinstance(out, SequenceFailure):
            if not out.error or len(out.reasons) != len(vols):
                raise Finding("invariant", "a SequenceFailure without its error or one reason a frame")
            return
        for name in ("root_positions", "segments", "local_rotations"):
            if not np.all(np.isfinite(np.asarray(getattr(out, name)))):
                raise Finding("invariant", f"Motion.{name} is not finite")
        if out.n_frames != len(vols):
            raise Finding("invariant", f"a Motion of {out.n_frames} frames for {len(vols)} volumes")


# --------------------------------------------------------------------------- files


_CASE_DIRS: list[Path] = []


def _scratch(keep: bool = False) -> Path:
    """A fresh folder: removed after the case (``keep``: at exit, for the process's fixtures)."""
    d = Path(tempfile.mkdtemp(prefix="nssjax-fuzz-"))
    if keep:
        atexit.register(shutil.rmtree, d, ignore_errors=True)
    else:
        _CASE_DIRS.append(d)
    return d


def _clean_cases() -> None:
    while _CASE_DIRS:
        shutil.rmtree(_CASE_DIRS.pop(), ignore_errors=True)


_GOOD_NPZ: dict[str, bytes] = {}


def _good_npz() -> bytes:
    if "seq" not in _GOOD_NPZ:
        from nssjax.io import save_sequence
        from nssjax.types import Volume

        occ = np.zeros((2, 5, 5, 5), bool)
        occ[:, 1:4, 1:4, 1:4] = True
        d = _scratch(keep=True)
        p = save_sequence(d / "good.npz", [Volume(o, 50.0) for o in occ], fps=10.0)
        _GOOD_NPZ["seq"] = p.read_bytes()
    return _GOOD_NPZ["seq"]


ODD_MEMBERS = {
    "occupancy": [np.zeros((4, 4, 4), np.float32), np.array(3), np.zeros((1, 1, 2, 2, 2), bool),
                  np.zeros((0, 4, 4), bool), np.full((3, 3, 3), 2, np.int64), np.array(["a", "b"]),
                  np.ones((2, 3, 3, 3), np.uint8), np.zeros((3, 3, 3), complex)],
    "voxel_size": [np.array([-1.0, 1, 1]), np.array(np.nan), np.array(["50"]), np.zeros(2), np.array(1e300),
                   np.array(0.0), np.array([50.0, 50.0, 50.0, 50.0])],
    "origin": [np.zeros((7, 3)), np.array([np.inf, 0, 0]), np.array("o"), np.zeros(2), np.zeros((2, 3))],
    "fps": [np.array(np.nan), np.array([1.0, 2.0]), np.array("x"), np.array(-3.0), np.array(1e-300), np.array(True)],
    "rig_K": [np.zeros((1, 3, 3)), np.eye(3)],
    "capture_frame_indices": [np.array([-1, 0]), np.array([0.5])],
}  # fmt: skip


@st.composite
def npz_specs(draw) -> dict:
    how = draw(st.sampled_from(["bytes", "members"]))
    if how == "bytes":
        ops = draw(
            st.lists(
                st.tuples(
                    st.sampled_from(["truncate", "flip", "zero", "junk", "empty", "random"]),
                    st.floats(0.0, 1.0),
                    st.integers(1, 64),
                ),
                min_size=1,
                max_size=3,
            )
        )
        return {"how": how, "ops": ops, "suffix": ".npz"}
    members = {}
    for key in draw(st.lists(st.sampled_from(sorted(ODD_MEMBERS)), min_size=1, max_size=3, unique=True)):
        members[key] = draw(st.integers(0, len(ODD_MEMBERS[key]) - 1))
    return {"how": how, "members": members, "suffix": draw(st.sampled_from([".npz", ".npy"]))}


def _mutate(data: bytes, ops, seed_: int = 0) -> bytes:
    rng = np.random.default_rng(seed_)
    buf = bytearray(data)
    for op, where, size in ops:
        at = int(where * max(len(buf) - 1, 0))
        if op == "truncate":
            buf = buf[:at]
        elif op == "flip":
            for k in range(at, min(at + size, len(buf))):
                buf[k] ^= 0xFF
        elif op == "zero":
            buf[at : at + size] = bytes(len(buf[at : at + size]))
        elif op == "junk":
            buf[at:at] = rng.integers(0, 256, size).astype(np.uint8).tobytes()
        elif op == "empty":
            buf = bytearray()
        elif op == "random":
            buf = bytearray(rng.integers(0, 256, max(size, 8)).astype(np.uint8).tobytes())
    return bytes(buf)


def _write_npz_spec(spec: dict, folder: Path) -> Path:
    p = folder / f"case{spec['suffix']}"
    if spec["how"] == "bytes":
        p.write_bytes(_mutate(_good_npz(), spec["ops"]))
        return p
    arrays = {"occupancy": np.ones((2, 3, 3, 3), bool), "voxel_size": np.full(3, 50.0), "origin": np.zeros(3)}
    for key, k in spec["members"].items():
        arrays[key] = ODD_MEMBERS[key][k]
    if spec["suffix"] == ".npy":
        np.save(p, arrays["occupancy"])
    else:
        np.savez(p, **arrays)
    return p


def check_npz(spec: dict) -> None:
    from nssjax.io import load_capture, load_sequence, load_volume, sequence_fps

    folder = _scratch()
    p = _write_npz_spec(spec, folder)
    for fn in (load_sequence, load_volume, sequence_fps, load_capture):
        with _own_errors_only(f"{fn.__name__}({p.name})"):
            try:
                out = fn(p)
            except _nssjax_error():
                continue
        if fn is load_sequence:
            for v in out:
                if not (np.all(np.isfinite(v.voxel_size)) and np.all(v.voxel_size > 0)):
                    raise Finding("invariant", f"load_sequence gave voxel size {v.voxel_size}")
        if fn is sequence_fps and out is not None and not (np.isfinite(out) and out > 0):
            raise Finding("invariant", f"sequence_fps gave {out!r}")


NPY_HEADERS = [
    "{'descr': '|b1', 'fortran_order': False, 'shape': (100000, 100000, 100000), }",
    "{'descr': '<f8', 'fortran_order': False, 'shape': (4, 4, 4), }",
    "{'descr': '|O', 'fortran_order': False, 'shape': (2,), }",
    "{'descr': '|b1', 'fortran_order': True, 'shape': (3, 3, 3), }",
    "{'descr': '|b1', 'fortran_order': False, 'shape': (-1, 3, 3), }",
    "{'descr': '|b1', 'fortran_order': False, 'shape': (3, 3, 3, 3, 3, 3), }",
    "{'descr': '<U9', 'fortran_order': False, 'shape': (3,), }",
    "not a dict",
    "{'descr': '|b1', 'fortran_order': False, 'shape': (3, 3, 3), }",
]


@st.composite
def npy_specs(draw) -> dict:
    return {
        "header": draw(st.integers(0, len(NPY_HEADERS) - 1)),
        "version": draw(st.sampled_from([b"\x01\x00", b"\x02\x00", b"\x03\x00", b"\x09\x00"])),
        "payload": draw(st.integers(0, 200)),
        "magic": draw(st.sampled_from([b"\x93NUMPY", b"\x93NUMPZ"])),
    }


def check_npy(spec: dict) -> None:
    from nssjax.io import load_sequence, load_volume

    header = NPY_HEADERS[spec["header"]]
    header += " " * (118 - len(header) % 64) + "\n"
    n = 2 if spec["version"] == b"\x01\x00" else 4
    head = spec["magic"] + spec["version"] + len(header).to_bytes(n, "little") + header.encode("latin1")
    p = _scratch() / "case.npy"
    p.write_bytes(head + b"\x01" * spec["payload"])
    for fn in (load_sequence, load_volume):
        with _own_errors_only(f"{fn.__name__}(npy)"):
            try:
                fn(p, voxel_size=50.0)
            except _nssjax_error():
                pass


# BVH

JUNK = ["nan", "inf", "-inf", "1e400", "-0", "{", "}", "JOINT", "End", "ROOT", "CHANNELS", "OFFSET", "\x00", "é",
        "MOTION", "Frames:", "9999999999999999999999", "0x10", "1_000", "Xrotation", "7", "-7"]  # fmt: skip


@st.composite
def bvh_specs(draw) -> dict:
    n_joints = draw(st.integers(1, 8))
    parents = [-1] + [draw(st.integers(0, k - 1)) for k in range(1, n_joints)]
    chans = [draw(st.sampled_from([0, 3, 6])) for _ in range(n_joints)]
    chans[0] = draw(st.sampled_from([3, 6]))
    return {
        "parents": parents,
        "channels": chans,
        "frames": draw(st.integers(0, 4)),
        "frame_time": draw(st.sampled_from(["0.0333333", "0.1", "1e-9", "1e9", "0", "-0.1", "nan", "abc"])),
        "values": draw(st.sampled_from([1.0, 90.0, 1e6, 1e300])),
        "edits": draw(
            st.lists(
                st.tuples(st.sampled_from(["delete", "repeat", "replace", "swap"]), st.floats(0, 1),
                          st.integers(0, len(JUNK) - 1)),
                max_size=3,
            )
        ),  # fmt: skip
        "wrap": draw(st.sampled_from(["", "bom", "crlf", "tabs", "latin1", "deep", "nul"])),
        "seed": draw(st.integers(0, 2**16)),
    }


def bvh_text(spec: dict) -> str:
    """The (valid, before ``edits``) BVH text of a spec."""
    rng = np.random.default_rng(spec["seed"])
    parents, chans = spec["parents"], spec["channels"]
    names = [f"J{k}" for k in range(len(parents))]
    kids: dict[int, list[int]] = {k: [] for k in range(len(parents))}
    for k, p in enumerate(parents):
        if p >= 0:
            kids[p].append(k)
    rot = ["Zrotation", "Xrotation", "Yrotation"]
    lines = ["HIERARCHY"]
    order: list[int] = []
    stack: list[tuple[bool, int, int]] = [(True, 0, 0)]
    while stack:
        opening, k, d = stack.pop()
        pad = "  " * d
        if opening:
            order.append(k)
            ch = (["Xposition", "Yposition", "Zposition"] if chans[k] == 6 else []) + (rot if chans[k] else [])
            lines += [f"{pad}{'ROOT' if k == 0 else 'JOINT'} {names[k]}", pad + "{",
                      f"{pad}  OFFSET {' '.join(f'{x:.3f}' for x in rng.normal(0, 10, 3))}",
                      f"{pad}  CHANNELS {len(ch)} {' '.join(ch)}".rstrip()]  # fmt: skip
            stack.append((False, k, d))
            stack.extend((True, c, d + 1) for c in reversed(kids[k]))
        else:
            if not kids[k]:
                lines += [f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 0 5", pad + "  }"]
            lines.append(pad + "}")
    n_ch = sum(chans[k] for k in order)
    lines += ["MOTION", f"Frames: {spec['frames']}", f"Frame Time: {spec['frame_time']}"]
    for _ in range(spec["frames"]):
        lines.append(" ".join(f"{x:.6g}" for x in rng.uniform(-1, 1, n_ch) * spec["values"]))
    tokens_lines = [line.split(" ") for line in lines]
    flat = [(i, j) for i, t in enumerate(tokens_lines) for j in range(len(t))]
    for op, where, junk in spec["edits"]:
        if not flat:
            break
        i, j = flat[int(where * (len(flat) - 1))]
        toks = tokens_lines[i]
        if j >= len(toks):
            continue
        if op == "delete":
            del toks[j]
        elif op == "repeat":
            toks.insert(j, toks[j])
        elif op == "replace":
            toks[j] = JUNK[junk]
        elif op == "swap" and i + 1 < len(tokens_lines):
            tokens_lines[i], tokens_lines[i + 1] = tokens_lines[i + 1], tokens_lines[i]
    return "\n".join(" ".join(t) for t in tokens_lines) + "\n"


def _deep(depth: int) -> str:
    head = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(depth):
        head += [f"JOINT j{k}", "{", "OFFSET 0 0 1", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    head += ["End Site", "{", "OFFSET 0 0 1", "}"] + ["}"] * (depth + 1)
    return "\n".join(head + ["MOTION", "Frames: 1", "Frame Time: 0.1", " ".join(["5"] * 3 * (depth + 1))]) + "\n"


def bvh_bytes(spec: dict) -> bytes:
    text = _deep(1200 + spec["seed"] % 800) if spec["wrap"] == "deep" else bvh_text(spec)
    if spec["wrap"] == "bom":
        return b"\xef\xbb\xbf" + text.encode()
    if spec["wrap"] == "crlf":
        return text.replace("\n", "\r\n").encode()
    if spec["wrap"] == "tabs":
        return text.replace(" ", "\t").encode()
    if spec["wrap"] == "latin1":
        return text.replace("J", "\xc9").encode("latin1")
    if spec["wrap"] == "nul":
        return text.encode() + b"\x00\x00"
    return text.encode("utf-8", errors="replace")


def check_bvh(spec: dict) -> None:
    from nssjax.io.bvh import bvh_forward_kinematics, format_bvh, parse_bvh, read_bvh

    p = _scratch() / "case.bvh"
    p.write_bytes(bvh_bytes(spec))
    with _own_errors_only("read_bvh"):
        try:
            bvh = read_bvh(p)
        except _nssjax_error():
            return
    with _own_errors_only("bvh_forward_kinematics / format_bvh of a parsed file"):
        fk = bvh_forward_kinematics(bvh)
        if not (np.all(np.isfinite(fk.positions)) and np.all(np.isfinite(fk.rotations))):
            raise Finding("invariant", f"a BVH that parses has non-finite forward kinematics ({p.name})")
        try:
            again = parse_bvh(format_bvh(bvh))
        except _nssjax_error() as exc:  # what read_bvh accepted, format_bvh and parse_bvh must too
            raise Finding("invariant", f"a BVH that parses does not round-trip: {type(exc).__name__}: {exc}") from exc
        if again.names != bvh.names or again.motion.shape != bvh.motion.shape:
            raise Finding("invariant", "format_bvh -> parse_bvh changed the hierarchy")
        tol = 1e-6 + 1e-12 * np.abs(bvh.motion)
        if bvh.motion.size and not np.all(np.abs(again.motion - bvh.motion) <= tol + 1e-6):
            raise Finding("invariant", "format_bvh -> parse_bvh changed the motion beyond its 6 decimals")


# TOML calibration

_TOML: dict[str, str] = {}


def _good_toml() -> str:
    if "rig" not in _TOML:
        import nssjax.synth as S
        from nssjax.capture.rigfiles import write_toml_rig

        p = _scratch(keep=True) / "rig.toml"
        write_toml_rig(p, S.ring_rig(np.array([0.0, 0.0, 900.0]), 3))
        _TOML["rig"] = p.read_text()
    return _TOML["rig"]


TOML_JUNK = ["nan", "inf", "-1", "0", "true", '"x"', "[]", "[[1, 2], [3]]", "1e400", "[1, 2, 3]", "{}", "= ="]


@st.composite
def toml_specs(draw) -> dict:
    edits = draw(
        st.lists(
            st.tuples(st.sampled_from(["value", "delete", "key", "dup"]), st.floats(0, 1),
                      st.integers(0, len(TOML_JUNK) - 1)),
            min_size=1, max_size=4,
        )
    )  # fmt: skip
    return {"edits": edits, "unit": draw(st.sampled_from(["m", "mm", "cm", "furlong"]))}


def toml_text(spec: dict) -> str:
    lines = _good_toml().splitlines()
    for op, where, junk in spec["edits"]:
        if not lines:
            break
        i = int(where * (len(lines) - 1))
        line = lines[i]
        if op == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + TOML_JUNK[junk]
        elif op == "delete":
            del lines[i]
        elif op == "key" and "=" in line:
            lines[i] = "zz" + line
        elif op == "dup":
            lines.insert(i, line)
    return "\n".join(lines) + "\n"


def check_toml(spec: dict) -> None:
    from nssjax.capture import read_rig

    p = _scratch() / "calib.toml"
    p.write_text(toml_text(spec))
    with _own_errors_only("read_rig(.toml)"):
        try:
            rig = read_rig(p, unit=spec["unit"])
        except _nssjax_error():
            return
        for cam in rig:
            if not (np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.tvec)) and np.all(np.isfinite(cam.rvec))):
                raise Finding("invariant", f"read_rig gave camera {cam.name} non-finite parameters")


# --------------------------------------------------------------------------- the command line

_FIXTURES: dict[str, Path] = {}


def _fixtures() -> dict[str, Path]:
    """Input files the command-line cases use (made once a process)."""
    if _FIXTURES:
        return _FIXTURES
    import nssjax.synth as S
    from nssjax.io import save_sequence
    from nssjax.types import Volume

    d = _scratch(keep=True)
    blob = np.zeros((6, 6, 6), bool)
    blob[1:5, 1:5, 1:5] = True
    body = S.demo_volume(100.0)
    _FIXTURES["blobs"] = save_sequence(d / "blobs.npz", [Volume(blob, 50.0)] * 3, fps=10.0)
    _FIXTURES["body"] = save_sequence(d / "body.npz", [body, body], fps=10.0)
    damaged = d / "damaged.npz"
    damaged.write_bytes(_good_npz()[:100])
    _FIXTURES["damaged"] = damaged
    (d / "empty.npz").write_bytes(b"")
    _FIXTURES["empty"] = d / "empty.npz"
    (d / "frames").mkdir()
    for i in (1, 2, 10):
        save_sequence(d / "frames" / f"frame{i}.npz", [Volume(blob, 50.0)])
    _FIXTURES["folder"] = d / "frames"
    _FIXTURES["missing"] = d / "missing.npz"
    good = d / "good.bvh"
    good.write_text(_deep(3))
    _FIXTURES["bvh"] = good
    huge = d / "huge.bvh"
    huge.write_text(_deep(3).replace("Frame Time: 0.1", "Frame Time: 1e6"))
    _FIXTURES["bvh_huge"] = huge
    bom = d / "bom.bvh"
    bom.write_bytes(b"\xef\xbb\xbf" + _deep(3).encode())
    _FIXTURES["bvh_bom"] = bom
    return _FIXTURES


ODD_NUMBERS = ["-1", "0", "nan", "inf", "1e309", "abc", "1e-300", "10", "0.05", ""]
ODD_OUTPUTS = ["x.bvh", "x.trc", "x.csv", "x.npz", "x.ply", "x.txt", "/proc/x.bvh", "DIR", "m" * 250 + ".bvh",
               "missing/x.bvh", "x"]  # fmt: skip


@st.composite
def cli_specs(draw, quick: bool = False) -> dict:
    """``quick``: no input that runs the whole pipeline (the body), no synth (for the CI slice)."""
    command = draw(st.sampled_from(["run", "run", "run", "simulate", "config", "bogus"] + ([] if quick else ["synth"])))
    spec = {"command": command}
    if command == "run":
        inputs = ["blobs", "blobs", "damaged", "empty", "folder", "missing"] + ([] if quick else ["body"])
        spec["input"] = draw(st.sampled_from(inputs))
        spec["output"] = draw(st.sampled_from(ODD_OUTPUTS))
        spec["options"] = draw(
            st.lists(
                st.tuples(st.sampled_from(["--fps", "--voxel-mm", "--cutoff-hz", "--channel-order", "--units",
                                           "--up", "--refine", "--figures"]),
                          st.integers(0, len(ODD_NUMBERS) - 1)),
                max_size=2, unique_by=lambda t: t[0],
            )
        )  # fmt: skip
    elif command == "synth":
        spec["options"] = draw(
            st.lists(
                st.tuples(st.sampled_from(["--height-mm", "--voxel-mm", "--frames", "--fps", "--bvh"]),
                          st.integers(0, len(ODD_NUMBERS) - 1)),
                min_size=1, max_size=2, unique_by=lambda t: t[0],
            )
        )  # fmt: skip
    elif command == "simulate":
        spec["input"] = draw(st.sampled_from(["bvh_huge", "bvh_bom", "missing", "bvh"]))
        spec["seconds"] = draw(st.sampled_from(["-1", "0", "nan", "0.05", "abc", "1e309"]))
    return spec


def _option_value(flag: str, k: int, folder: Path) -> str:
    if flag == "--channel-order":
        return ["QQQ", "ZXY", "XXX", "zxy", "", "XYZ", "ZXYZ", "YZX", "X", "ZYX"][k]
    if flag == "--units":
        return ["mm", "cm", "m", "km", "", "MM", "m", "cm", "mm", "in"][k]
    if flag == "--up":
        return ["z", "y", "x", "", "Z", "-z", "y", "z", "y", "q"][k]
    if flag == "--refine":
        return ["lm", "bogus", "", "lm", "gn", "LM", "lm", "x", "lm", "none"][k]
    if flag == "--figures":
        (folder / "afile").write_text("x")
        return [str(folder / "figs"), str(folder / "afile"), "/proc/figs", ""][k % 4]
    if flag == "--bvh":
        fx = _fixtures()
        return str([fx["bvh"], fx["bvh_huge"], fx["bvh_bom"], fx["missing"]][k % 4])
    return ODD_NUMBERS[k]


def cli_argv(spec: dict, folder: Path) -> list[str]:
    fx = _fixtures()
    cmd = spec["command"]
    if cmd == "run":
        out = spec["output"]
        out = str(folder) if out == "DIR" else out if out.startswith("/") else str(folder / out)
        argv = ["run", str(fx[spec["input"]]), "-o", out, "--quiet"]
        for flag, k in spec["options"]:
            argv += [flag, _option_value(flag, k, folder)]
        return argv
    if cmd == "synth":
        argv = ["synth", "--out", str(folder / "synth"), "--quiet"]
        opts = dict(spec["options"])
        argv += ["--frames", _option_value("--frames", opts.pop("--frames"), folder) if "--frames" in opts else "2"]
        argv += ["--voxel-mm", _option_value("--voxel-mm", opts.pop("--voxel-mm"), folder) if "--voxel-mm" in opts
                 else "100"]  # fmt: skip
        for flag, k in opts.items():
            argv += [flag, _option_value(flag, k, folder)]
        return argv
    if cmd == "simulate":
        return ["simulate", str(fx[spec["input"]]), "--seconds", spec["seconds"], "--out", str(folder / "sim"),
                "--no-plot"]  # fmt: skip
    if cmd == "config":
        return ["config"]
    return [cmd]


def _cheap_enough(argv: list[str]) -> bool:
    """Command lines whose work would take minutes (a long synthetic or simulated clip) are skipped."""
    try:
        if "synth" in argv:
            frames = float(argv[argv.index("--frames") + 1])
            voxel = float(argv[argv.index("--voxel-mm") + 1])
            if np.isfinite(frames) and np.isfinite(voxel) and frames > 3 and voxel > 0:
                return False
            if np.isfinite(voxel) and 0 < voxel < 40:
                return False
        if "simulate" in argv:
            s = float(argv[argv.index("--seconds") + 1])
            return not (np.isfinite(s) and s > 0.2)
    except (ValueError, IndexError):
        return True
    return True


def check_cli(spec: dict) -> None:
    from nssjax.cli import main

    folder = _scratch()
    argv = cli_argv(spec, folder)
    if not _cheap_enough(argv):
        return
    before = set(folder.rglob("*"))
    err, out = io.StringIO(), io.StringIO()
    with _own_errors_only(f"nssjax.cli.main({argv!r})"):
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            rc = main(argv)
    text = err.getvalue()
    if "Traceback" in text:
        raise Finding("raw traceback", f"nssjax {argv[0]} printed a traceback:\n{text[-2000:]}")
    if rc not in (0, 1, 2):
        raise Finding("invariant", f"exit status {rc!r}")
    leftovers = [q for q in set(folder.rglob("*")) - before if q.name.startswith(".")]
    if leftovers:
        raise Finding("partial output", f"temporary files left: {[q.name[:60] for q in leftovers]}")
    if rc != 0 and argv[0] == "run":
        made = [q for q in set(folder.rglob("*")) - before if q.suffix in (".bvh", ".trc", ".csv", ".ply")]
        if made:
            raise Finding("partial output", f"exit {rc} but outputs were written: {[q.name for q in made]}")


# --------------------------------------------------------------------------- subprocesses


def _subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("JAX_PLATFORMS", "cpu")
    return env


@st.composite
def interrupt_specs(draw) -> dict:
    return {"delay": draw(st.floats(0.5, 25.0)), "output": draw(st.sampled_from(["x.bvh", "x.trc", "x.npz"]))}


def check_interrupt(spec: dict) -> None:
    from nssjax.io.bvh import read_bvh

    folder = _scratch()
    target = folder / spec["output"]
    cmd = [sys.executable, "-m", "nssjax", "run", str(_fixtures()["body"]), "-o", str(target), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_subprocess_env())
    try:
        proc.wait(timeout=spec["delay"])
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise Finding("hang", f"nssjax run did not stop within 120 s of SIGINT ({spec})") from None
    text = stderr.decode(errors="replace")
    swallowed = "Exception ignored" in text and "KeyboardInterrupt" in text
    if swallowed and (proc.returncode == 0 or target.exists()):  # ignored by Python and not caught up by nssjax
        raise Finding(
            "swallowed SIGINT",
            f"SIGINT after {spec['delay']:.1f} s landed in a callback that Python ignores exceptions of: the run went "
            f"on (exit {proc.returncode}, {target.name} {'written' if target.exists() else 'not written'}):\n"
            + "\n".join(text.splitlines()[:8]),
        )
    if "Traceback" in text and not swallowed:  # (Python prints the ignored one's traceback itself)
        raise Finding("raw traceback", f"SIGINT after {spec['delay']:.1f} s:\n{text[-2000:]}")
    temps = [q.name for q in folder.iterdir() if q.name.startswith(".")]
    if temps:
        raise Finding("partial output", f"temporary files left after SIGINT: {temps}")
    if proc.returncode not in (0, 1, 130, -signal.SIGINT):
        raise Finding("invariant", f"exit status {proc.returncode} after SIGINT")
    if target.exists() and target.suffix == ".bvh":
        try:
            read_bvh(target)
        except _nssjax_error() as exc:
            raise Finding("partial output", f"{target.name} after SIGINT does not parse: {exc}") from exc
    if proc.returncode != 0 and target.exists():
        raise Finding("partial output", f"exit {proc.returncode} but {target.name} was written")


@st.composite
def determinism_specs(draw) -> dict:
    return {
        "voxel": draw(st.sampled_from([50.0, 75.0])),  # coarser bodies have too few voxels for a posture
        "frames": draw(st.integers(1, 3)),
        "subprocess": draw(st.booleans()),
    }


def check_determinism(spec: dict) -> None:
    import nssjax.synth as S
    from nssjax.cli import main
    from nssjax.io import save_sequence

    folder = _scratch()
    body = S.demo_volume(spec["voxel"])
    src = save_sequence(folder / "in.npz", [body] * spec["frames"], fps=10.0)
    outs = []
    for k in range(2):
        (folder / str(k)).mkdir()
        a = folder / str(k) / "a"  # one name: a TRC's header holds its file name
        argv = ["run", str(src), "-o", f"{a}.bvh", "-o", f"{a}.trc", "--quiet"]
        if spec["subprocess"]:
            r = subprocess.run([sys.executable, "-m", "nssjax", *argv], capture_output=True, env=_subprocess_env())
            rc, err = r.returncode, r.stderr.decode(errors="replace")
        else:
            e = io.StringIO()
            quiet = contextlib.redirect_stdout(io.StringIO())
            with _own_errors_only("nssjax run"), contextlib.redirect_stderr(e), quiet:
                rc = main(argv)
            err = e.getvalue()
        if "Traceback" in err:
            raise Finding("raw traceback", err[-2000:])
        files = [Path(f"{a}{s}") for s in (".bvh", ".trc")]
        outs.append((rc, [f.read_bytes() if f.exists() else b"" for f in files]))
    if outs[0] != outs[1]:
        raise Finding("determinism", f"two runs of the same input gave different files or exit statuses ({spec})")
    if outs[0][0] != 0:
        raise Finding("invariant", f"nssjax run failed (exit {outs[0][0]}) on the built-in body ({spec}): {err[-800:]}")


# --------------------------------------------------------------------------- the campaign


@dataclass(frozen=True)
class Family:
    strategy: Callable[[], st.SearchStrategy]
    check: Callable[[dict], None]
    weight: float  # share of --cases
    batch: int  # hypothesis examples a run (the time budget is checked between them)
    isolate: bool = False  # run each case in the worker process (a hard crash becomes a finding)


FAMILIES: dict[str, Family] = {  # run in this order: the costly ones last, so that time left passes on to them
    "npz": Family(npz_specs, check_npz, 0.18, 50),
    "npy": Family(npy_specs, check_npy, 0.08, 50),
    "bvh": Family(bvh_specs, check_bvh, 0.22, 50),
    "toml": Family(toml_specs, check_toml, 0.10, 50),
    "cli": Family(cli_specs, check_cli, 0.07, 10),
    "interrupt": Family(interrupt_specs, check_interrupt, 0.0005, 1),
    "determinism": Family(determinism_specs, check_determinism, 0.0005, 1),
    "volume": Family(volume_specs, check_volume, 0.30, 25, isolate=True),
    "sequence": Family(sequence_specs, check_sequence, 0.04, 5, isolate=True),
}


# --------------------------------------------------------------------------- the worker process

CASE_TIMEOUT_S = 900.0  # a case that runs longer in the worker is a hang (the slowest seen: 97 s)


def _check_selftest(spec: dict) -> None:
    """The worker's own test (tests/test_fuzz_slice.py): ``crash`` kills the process as a segfault
    would, ``finding`` raises one, anything else passes."""
    if spec.get("crash"):
        sys.stderr.write("selftest: about to crash\n")
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGSEGV)
    if spec.get("finding"):
        raise Finding("invariant", "selftest finding")


_CHECKS = {name: fam.check for name, fam in FAMILIES.items()} | {"selftest": _check_selftest}


def _worker_loop(fd: int) -> None:
    """The worker's side: run ``(family, spec, kwargs)`` requests until the parent closes the socket."""
    from multiprocessing.connection import Connection

    conn = Connection(fd)
    while True:
        try:
            name, spec, kwargs = conn.recv()
        except EOFError:
            return
        try:
            _CHECKS[name](spec, **kwargs)
            reply = ("ok", "", "")
        except Finding as exc:
            reply = ("finding", exc.kind, exc.message)
        except BaseException as exc:  # the check's own bug: reported, the worker goes on
            reply = ("finding", "campaign error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=-3)}")
        finally:
            _clean_cases()
        conn.send(reply)


class Worker:
    """A child process (``fuzz.py --worker``) that runs cases of the isolated families, so that a
    case which kills its process (a segfault, the kernel's OOM killer, an abort in XLA) is a
    ``crash`` finding with its spec instead of the end of the campaign; the worker is restarted
    after a crash or a hang. Its stderr goes to a file whose tail the finding quotes."""

    def __init__(self, timeout_s: float = CASE_TIMEOUT_S):
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen | None = None
        self.conn = None
        self.log = None

    def _start(self) -> None:
        import socket
        from multiprocessing.connection import Connection

        ours, theirs = socket.socketpair()
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self.log,
            env=_subprocess_env(),
        )  # fmt: skip
        theirs.close()
        self.conn = Connection(ours.detach())

    def _stderr_tail(self, n: int = 1500) -> str:
        self.log.seek(0)
        text = self.log.read().decode(errors="replace")
        return text[-n:]

    def _stop(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
        if self.conn is not None:
            self.conn.close()
        if self.log is not None:
            self.log.close()
        self.proc = self.conn = self.log = None

    def close(self) -> None:
        self._stop()

    def call(self, name: str, spec: dict, **kwargs) -> None:
        """Run one case in the worker; raise its Finding here, or a ``crash`` / ``hang`` finding."""
        if self.proc is None or self.proc.poll() is not None:
            self._stop()
            self._start()
        self.log.seek(0)
        self.log.truncate()
        self.conn.send((name, spec, kwargs))
        if not self.conn.poll(self.timeout_s):
            tail = self._stderr_tail()
            self._stop()
            raise Finding("hang", f"the case ran over {self.timeout_s:.0f} s in the worker; its stderr:\n{tail}")
        try:
            status, kind, message = self.conn.recv()
        except (EOFError, ConnectionError):
            code = self.proc.wait()
            tail = self._stderr_tail()
            self._stop()
            how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit {code}"
            raise Finding("crash", f"the process running the case died ({how}); its stderr:\n{tail}") from None
        if status == "finding":
            raise Finding(kind, message)


@dataclass
class Stats:
    cases: int = 0
    seconds: float = 0.0
    slowest: tuple[float, str] = (0.0, "")
    findings: list[tuple[str, str, str]] = field(default_factory=list)  # (kind, message, smallest spec)


def run_family(
    name: str,
    n_cases: int,
    seed_: int,
    deadline: float,
    stats: Stats | None = None,
    strategy=None,
    *,
    journal=None,
    worker: Worker | None = None,
) -> Stats:
    """Up to ``n_cases`` cases of one family (fewer when ``time.monotonic()`` passes ``deadline``);
    ``strategy`` replaces the family's own (e.g. ``cli_specs(quick=True)``). ``journal`` (a text
    file) gets each case's spec *before* the case runs, flushed, and its outcome after, so that a
    process that dies names its case; ``worker`` runs the cases in a child process (see Worker)."""
    fam = FAMILIES[name]
    stats = stats or Stats()
    k = 0
    seen = set()
    last_failing: list = [None]  # the spec of the batch's last failing call (after shrinking: the smallest)
    while stats.cases < n_cases and time.monotonic() < deadline:
        last_failing[0] = None
        count = min(fam.batch, n_cases - stats.cases)

        @settings(max_examples=count, database=None, deadline=None, suppress_health_check=list(HealthCheck),
                  phases=[Phase.generate, Phase.shrink], print_blob=False, report_multiple_bugs=False)  # fmt: skip
        @seed(seed_ * 1_000_003 + k)
        @given(strategy if strategy is not None else fam.strategy())
        def prop(spec):
            if last_failing[0] is None:  # once a case fails, shrinking runs to its end (else: flaky)
                assume(time.monotonic() < deadline)
            kwargs = {"repeat": stats.cases % 4 == 0} if name == "volume" else {}
            if journal is not None:
                journal.write(f"{time.strftime('%H:%M:%S')} {name} #{stats.cases} {spec!r}\n")
                journal.flush()
            t = time.perf_counter()
            outcome = "ok"
            try:
                if worker is not None:
                    worker.call(name, spec, **kwargs)
                else:
                    fam.check(spec, **kwargs)
            except Finding as exc:
                last_failing[0] = spec
                outcome = exc.kind
                raise
            except BaseException as exc:
                outcome = type(exc).__name__
                raise
            finally:
                _clean_cases()
                dt = time.perf_counter() - t
                stats.cases += 1
                stats.seconds += dt
                if dt > stats.slowest[0]:
                    stats.slowest = (dt, repr(spec))
                if journal is not None:
                    journal.write(f"    {outcome} {dt:.2f} s\n")
                    journal.flush()

        try:
            prop()
        except Finding as exc:
            key = (exc.kind, exc.message.splitlines()[0][:120])
            if key not in seen:
                seen.add(key)
                stats.findings.append((exc.kind, exc.message, repr(last_failing[0])))
        except Exception as exc:  # e.g. hypothesis's FlakyFailure: a case that failed once, not on replay
            found = [e for e in getattr(exc, "exceptions", ()) if isinstance(e, Finding)]
            kind = found[0].kind + " (flaky)" if found else "campaign error"
            message = found[0].message if found else f"{type(exc).__name__}: {exc}"
            if (kind, message[:120]) not in seen:
                seen.add((kind, message[:120]))
                stats.findings.append((kind, message, repr(last_failing[0])))
        k += 1
    return stats


def allocate(n_cases: int, weights: list[float]) -> list[int]:
    """Cases per family: ``n_cases`` split by ``weights`` (largest remainders, so that they add up
    to ``n_cases`` exactly), at least one each."""
    total = sum(weights)
    raw = [max(n_cases, len(weights)) * w / total for w in weights]
    n = [max(1, int(r)) for r in raw]
    while sum(n) > max(n_cases, len(n)):  # the ones raised to 1 came out of the others
        i = min((k for k in range(len(n)) if n[k] > 1), key=lambda k: raw[k] - n[k])  # most over its share
        n[i] -= 1
    order = sorted(range(len(raw)), key=lambda i: raw[i] - n[i], reverse=True)
    for i in order[: max(0, n_cases - sum(n))]:
        n[i] += 1
    return n


def campaign(
    n_cases: int, seed_: int, budget_s: float, families=None, *, journal=None, isolate: bool = True
) -> dict[str, Stats]:
    """Run every family (``families``: a subset) for ``n_cases`` cases in all, within ``budget_s``;
    the isolated families' cases run in one worker process (``isolate=False``: in this one)."""
    names = list(families or FAMILIES)
    counts = allocate(n_cases, [FAMILIES[n].weight for n in names])
    start = time.monotonic()
    out: dict[str, Stats] = {}
    worker = Worker() if isolate and any(FAMILIES[n].isolate for n in names) else None
    try:
        for i, name in enumerate(names):
            n = counts[i]
            # each family gets its share of what is left of the budget (unused time passes on), at least
            # an even share's half (the subprocess families have few cases of many seconds each)
            left = budget_s - (time.monotonic() - start)
            rest = sum(FAMILIES[m].weight for m in names[i:])
            part = max(FAMILIES[name].weight / rest, 0.5 / (len(names) - i))
            deadline = time.monotonic() + max(left * part, 1.0)
            w = worker if FAMILIES[name].isolate else None
            out[name] = run_family(name, n, seed_, deadline, journal=journal, worker=w)
            s = out[name]
            print(f"{name:12s} {s.cases:6d} cases {s.seconds:8.1f} s {len(s.findings)} finding(s)", flush=True)
    finally:
        if worker is not None:
            worker.close()
    return out


def report(
    stats: dict[str, Stats], *, n_cases: int, seed_: int, budget_s: float, wall_s: float, families=None
) -> str:
    total = sum(s.cases for s in stats.values())
    n_find = sum(len(s.findings) for s in stats.values())
    raw = sum(k == "raw traceback" for s in stats.values() for k, _, _ in s.findings)
    lines = [
        "# Fuzz campaign (issue 28)",
        "",
        f"`python experiments/fuzz.py --cases {n_cases} --seed {seed_} --time-budget {budget_s:g}"
        + (f" --families {' '.join(families)}" if families else "")
        + "`: "
        f"{total} cases in {wall_s:.0f} s wall ({total / max(wall_s, 1e-9):.3g} cases/s on this machine's "
        f"shared 2 cores), {n_find} finding(s), {raw} raw traceback(s). Cases count every call of a check, "
        "hypothesis's shrinking calls included.",
        "",
        "| family | cases | seconds | s/case | findings | slowest call (s) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, s in stats.items():
        per = s.seconds / s.cases if s.cases else float("nan")
        lines.append(f"| {name} | {s.cases} | {s.seconds:.1f} | {per:.3f} | {len(s.findings)} | {s.slowest[0]:.2f} |")
    slow_name, slow = max(stats.items(), key=lambda kv: kv[1].slowest[0])
    lines += ["", f"Slowest call: {slow.slowest[0]:.2f} s, family `{slow_name}`, spec `{slow.slowest[1][:400]}`", ""]
    if n_find:
        lines += ["## Findings (smallest reproducer: `experiments.fuzz.check_<family>(spec)`)", ""]
        for name, s in stats.items():
            for kind, message, spec in s.findings:
                lines += [f"### {name}: {kind}", "", "```", message.strip()[:3000], "```", "",
                          f"spec: `{spec[:1500]}`", ""]  # fmt: skip
    else:
        lines += ["No findings: no exception other than nssjax's own errors, no invariant violated.", ""]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--worker"]:  # the child process of Worker
        _worker_loop(int(argv[1]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10_000, help="cases over all families (weighted by cost)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-budget", type=float, default=1200.0, help="seconds for the whole campaign")
    ap.add_argument("--families", nargs="*", default=None, choices=sorted(FAMILIES))
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--append", action="store_true", help="add this run's report below the file's (a second run)")
    ap.add_argument("--journal", type=Path, default=None,
                    help="each case's spec, written before the case runs, and its outcome (default: "
                         "fuzz-journal-seed<SEED>-<PID>.txt beside --out; removed after a campaign that ends normally "
                         "unless --keep-journal)")  # fmt: skip
    ap.add_argument("--keep-journal", action="store_true")
    ap.add_argument("--in-process", action="store_true",
                    help="run the volume and sequence families in this process, not in a worker process")  # fmt: skip
    args = ap.parse_args(argv)
    journal_path = args.journal or args.out.with_name(f"fuzz-journal-seed{args.seed}-{os.getpid()}.txt")
    t0 = time.monotonic()
    with open(journal_path, "w", encoding="utf-8") as journal:
        print(f"journal: {journal_path}", flush=True)
        stats = campaign(args.cases, args.seed, args.time_budget, args.families, journal=journal,
                         isolate=not args.in_process)  # fmt: skip
    text = report(stats, n_cases=args.cases, seed_=args.seed, budget_s=args.time_budget, wall_s=time.monotonic() - t0,
                  families=args.families)  # fmt: skip
    from nssjax.io.atomic import atomic_open

    if args.append and args.out.exists():
        text = args.out.read_text(encoding="utf-8") + "\n" + text.replace("# Fuzz campaign", "## A further run", 1)
    with atomic_open(args.out, "w", encoding="utf-8") as f:
        f.write(text)
    if not args.keep_journal:
        journal_path.unlink(missing_ok=True)
    print(text)
    return 1 if any(s.findings for s in stats.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
