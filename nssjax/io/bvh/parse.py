"""Biovision BVH motion files: the data (joints, channels, motion), reading and forward kinematics.

Vocabulary: a *joint* has an ``offset`` (3,) from its parent in file units, a tuple of
``channels`` (e.g. ``("Xposition", ..., "Zrotation", "Yrotation", "Xrotation")``) and
optionally an *end site* offset. Rotation channels compose intrinsically in the listed order:
``CHANNELS 3 Zrotation Xrotation Yrotation`` means ``R = Rz @ Rx @ Ry``, angles in degrees.
Position channels replace the matching component of the offset. Forward kinematics
(``bvh_forward_kinematics``, named apart from the kinematic model's) gives global joint
positions ``(T, J, 3)`` (file units) and global rotations ``(T, J, 3, 3)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float

from ...errors import BVHParseError, DataNotFoundError
from ...kinematics.rotations import euler_to_matrix

__all__ = [
    "BVH",
    "BVHJoint",
    "FK",
    "FRAME_TIME_RANGE",
    "MAX_DURATION_S",
    "bvh_forward_kinematics",
    "parse_bvh",
    "read_bvh",
]

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")

FRAME_TIME_RANGE = (1e-5, 100.0)
"""Frame times (s) a BVH file may declare: 100 kHz to a frame every 100 s (the capture rates
``nssjax.io.sequence_fps`` accepts). A larger one is a damaged or mistyped header, and every
consumer that resamples the clip (``synth.bvh_motion``, ``nssjax simulate``) would allocate
its duration times the output rate."""

MAX_DURATION_S = 86_400.0
"""The longest clip (frames x frame time, s) a BVH file may declare: one day."""


@dataclass(frozen=True)
class BVHJoint:
    name: str
    parent: int  # index into BVH.joints, -1 for the root
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    end_site: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class BVH:
    """A parsed BVH file: joints in file order (parents before children), motion per frame."""

    joints: tuple[BVHJoint, ...]
    frame_time: float
    motion: Float[np.ndarray, "T C"]
    path: str | None = None

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> Float[np.ndarray, "J 3"]:
        return np.array([j.offset for j in self.joints], dtype=np.float64)

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise KeyError(f"no joint named {name!r} in {self.path or 'BVH'}; joints: {self.names}")

    def channel_slices(self) -> list[slice]:
        out, start = [], 0
        for j in self.joints:
            out.append(slice(start, start + len(j.channels)))
            start += len(j.channels)
        return out

    def children(self, i: int) -> list[int]:
        return [k for k, j in enumerate(self.joints) if j.parent == i]


@dataclass(frozen=True, eq=False)
class FK:
    """Forward kinematics of a BVH: global positions and rotations per frame and joint."""

    positions: Float[np.ndarray, "T J 3"]
    rotations: Float[np.ndarray, "T J 3 3"]
    end_sites: dict[int, Float[np.ndarray, "T 3"]]


class _Tokens:
    """Whitespace tokens with their 1-based line numbers."""

    def __init__(self, lines: list[str], path: str | None):
        self.items: list[tuple[str, int]] = []
        self.path = path
        self.lines = lines
        for n, line in enumerate(lines, start=1):
            for tok in line.split():
                self.items.append((tok, n))
        self.pos = 0

    def error(self, message: str, line: int | None = None) -> BVHParseError:
        """A parse error at ``line`` (default: the last token's)."""
        if line is None:
            line = self.items[self.pos - 1][1] if self.pos else 1
        return BVHParseError(message, line=line, path=self.path)

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise self.error(f"file ends early: expected {what} (truncated file?)", line=last)
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(f"'{word}'")
        if tok != word:
            raise self.error(f"expected '{word}', found '{tok}'", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"{what} must be a number, found '{tok}'", line) from None
        if not np.isfinite(value):
            raise self.error(f"{what} must be finite, found '{tok}'", line)
        return value

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None


def _joint_name(tk: _Tokens, what: str) -> str:
    """The name after ``ROOT`` or ``JOINT``: a word, not a brace (a name left out of the file)."""
    name, line = tk.next(what)
    if name in ("{", "}"):
        raise tk.error(f"{what} is missing: found '{name}' where the name should be", line)
    return name


def _joint_header(tk: _Tokens, name: str, parent: int, joints: list[BVHJoint]) -> None:
    """Read ``{ OFFSET x y z CHANNELS n ...`` of one joint and append it to ``joints``."""
    tk.expect("{")
    tk.expect("OFFSET")
    offset = tuple(tk.number(f"OFFSET of joint '{name}'") for _ in range(3))
    tok, line = tk.next(f"CHANNELS of joint '{name}'")
    if tok != "CHANNELS":
        raise tk.error(f"joint '{name}': expected 'CHANNELS', found '{tok}'", line)
    tok, line = tk.next("the channel count")
    try:
        count = int(tok)
    except ValueError:
        raise tk.error(f"joint '{name}': channel count must be an integer, found '{tok}'", line) from None
    if not 0 <= count <= 6:
        raise tk.error(f"joint '{name}': channel count must be 0..6, found {count}", line)
    channels = []
    for _ in range(count):
        ch, cl = tk.next(f"a channel name of joint '{name}'")
        if ch not in _CHANNELS:
            raise tk.error(
                f"joint '{name}': unknown channel '{ch}' (declared {count} channels; expected "
                f"names from {', '.join(_CHANNELS)})",
                cl,
            )
        channels.append(ch)
    if len(set(channels)) != len(channels):
        raise tk.error(f"joint '{name}': repeated channel in {channels}", line)
    joints.append(BVHJoint(name, parent, offset, tuple(channels)))  # type: ignore[arg-type]


def _parse_hierarchy(tk: _Tokens, root: str) -> list[BVHJoint]:
    """The joints of the ROOT named ``root``, in file order. Iterative (a stack of open joints),
    so a chain of any depth parses: a 1,500-deep chain would overflow Python's recursion limit."""
    joints: list[BVHJoint] = []
    _joint_header(tk, root, -1, joints)
    stack = [0]  # joints whose '}' is still to come
    while stack:
        index = stack[-1]
        name = joints[index].name
        tok, line = tk.next(f"'JOINT', 'End Site' or '}}' closing joint '{name}'")
        if tok == "}":
            stack.pop()
        elif tok == "JOINT":
            child = _joint_name(tk, f"the name of a joint under '{name}'")
            _joint_header(tk, child, index, joints)
            stack.append(len(joints) - 1)
        elif tok == "End":
            site, sl = tk.next("'Site'")
            if site != "Site":
                raise tk.error(f"expected 'End Site', found 'End {site}'", sl)
            tk.expect("{")
            tk.expect("OFFSET")
            end = tuple(tk.number(f"End Site OFFSET of joint '{name}'") for _ in range(3))
            tk.expect("}")
            j = joints[index]
            joints[index] = BVHJoint(j.name, j.parent, j.offset, j.channels, end)  # type: ignore[arg-type]
        else:
            raise tk.error(f"joint '{name}': unexpected '{tok}'", line)
    return joints


def parse_bvh(text: str, path: str | None = None) -> BVH:
    """Parse the text of a BVH file; errors carry the line number."""
    if text.startswith("\ufeff"):  # a UTF-8 byte order mark (some Windows exporters write one)
        text = text[1:]
    lines = text.splitlines()
    # The MOTION header is read line by line: frame rows must hold exactly the channel count.
    motion_line = next((n for n, line in enumerate(lines) if line.strip() == "MOTION"), None)
    joints = _read_hierarchy(lines if motion_line is None else lines[:motion_line], path)
    if motion_line is None:
        last = len(lines) if lines else 1
        raise BVHParseError("no MOTION section (truncated file?)", line=last, path=path)
    n_frames, frame_time, pos = _motion_header(lines, motion_line + 1, path)
    n_channels = sum(len(j.channels) for j in joints)
    motion = _frame_rows(lines, pos, n_frames, n_channels, path)
    return BVH(tuple(joints), frame_time, motion, path)


def _read_hierarchy(head: list[str], path: str | None) -> list[BVHJoint]:
    """The joints of the ``HIERARCHY ROOT ...`` section (the lines before ``MOTION``): one root, nothing after it."""
    tk = _Tokens(head, path)
    tok, line = tk.next("'HIERARCHY'")
    if tok != "HIERARCHY":
        raise tk.error(f"a BVH file starts with 'HIERARCHY', found {_show(tok)}", line)
    tok, line = tk.next("'ROOT'")
    if tok != "ROOT":
        raise tk.error(f"expected 'ROOT', found '{tok}'", line)
    root = _joint_name(tk, "the root's name")
    joints = _parse_hierarchy(tk, root)
    if tk.peek() is not None:
        tok, line = tk.next("")
        raise tk.error(f"unexpected '{tok}' after the hierarchy (one ROOT per file)", line)
    return joints


def _header_line(lines: list[str], pos: int, key: str, path: str | None) -> tuple[str, int]:
    """The value after ``key`` on the first non-blank line from index ``pos``, and the index after
    that line (which is also its 1-based line number, for messages)."""
    while pos < len(lines) and not lines[pos].strip():
        pos += 1
    if pos >= len(lines):
        raise BVHParseError(f"file ends early: expected '{key}' (truncated file?)", line=len(lines), path=path)
    text_line = lines[pos].strip()
    pos += 1
    if not text_line.startswith(key):
        raise BVHParseError(f"expected '{key}', found '{text_line[:40]}'", line=pos, path=path)
    return text_line[len(key) :].strip(), pos


def _motion_header(lines: list[str], pos: int, path: str | None) -> tuple[int, float, int]:
    """``Frames:`` and ``Frame Time:`` from line index ``pos`` on, checked against the capture rates
    and the longest clip a file may declare; returns them and the index of the first frame row."""
    value, pos = _header_line(lines, pos, "Frames:", path)
    ln = pos
    try:
        n_frames = int(value)
    except ValueError:
        raise BVHParseError(f"'Frames:' needs an integer, found '{value}'", line=ln, path=path) from None
    if n_frames < 0:
        raise BVHParseError(f"'Frames:' must not be negative, found {n_frames}", line=ln, path=path)
    value, pos = _header_line(lines, pos, "Frame Time:", path)
    ln = pos
    try:
        frame_time = float(value)
    except ValueError:
        raise BVHParseError(f"'Frame Time:' needs a number, found '{value}'", line=ln, path=path) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise BVHParseError(f"'Frame Time:' must be positive, found {value}", line=ln, path=path)
    lo, hi = FRAME_TIME_RANGE
    if not lo <= frame_time <= hi:
        raise BVHParseError(
            f"'Frame Time:' {frame_time:g} s is no capture rate (expected {lo:g} to {hi:g} s a frame, "
            f"{1 / hi:g} to {1 / lo:g} Hz): a damaged or mistyped header; fix the file's 'Frame Time:' line",
            line=ln,
            path=path,
        )
    if n_frames * frame_time > MAX_DURATION_S:
        raise BVHParseError(
            f"{n_frames} frames of {frame_time:g} s declare a clip of {n_frames * frame_time:.4g} s, longer than "
            f"{MAX_DURATION_S:g} s (a day): a damaged or mistyped header; fix 'Frames:' or 'Frame Time:'",
            line=ln,
            path=path,
        )
    return n_frames, frame_time, pos


def _frame_rows(
    lines: list[str], pos: int, n_frames: int, n_channels: int, path: str | None
) -> Float[np.ndarray, "T C"]:
    """The ``n_frames`` motion rows from line index ``pos`` on (blank lines skipped), each of exactly
    ``n_channels`` finite numbers, and nothing but blank lines after them."""
    rows = sum(1 for line in lines[pos:] if line.strip())
    if n_frames > rows:  # refused before allocating for a count the file cannot hold (one line a frame)
        raise BVHParseError(
            f"file ends after {rows} of the {n_frames} frames that 'Frames:' declares (truncated file?)",
            line=len(lines),
            path=path,
        )
    motion = np.empty((n_frames, n_channels), dtype=np.float64)
    t = 0
    while t < n_frames:
        if pos >= len(lines):
            raise BVHParseError(
                f"file ends after {t} of the {n_frames} frames that 'Frames:' declares (truncated file?)",
                line=len(lines),
                path=path,
            )
        row = lines[pos].split()
        pos += 1
        if not row:
            continue
        if len(row) != n_channels:
            raise BVHParseError(
                f"frame {t} has {len(row)} values, the hierarchy declares {n_channels} channels",
                line=pos,
                path=path,
            )
        try:
            motion[t] = [float(v) for v in row]
        except ValueError:
            bad = next(v for v in row if not _is_float(v))
            raise BVHParseError(f"frame {t}: non-numeric value '{bad}'", line=pos, path=path) from None
        if not np.all(np.isfinite(motion[t])):
            raise BVHParseError(f"frame {t}: NaN or infinite value", line=pos, path=path)
        t += 1
    for rest in range(pos, len(lines)):
        if lines[rest].strip():
            raise BVHParseError(
                f"more frame data than the {n_frames} frames 'Frames:' declares",
                line=rest + 1,
                path=path,
            )
    return motion


def _show(tok: str) -> str:
    """A token for a message: quoted, with invisible or control characters escaped."""
    return f"'{tok}'" if tok.isprintable() else f"{tok!r} (it holds invisible characters)"


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_bvh(path: str | os.PathLike) -> BVH:
    """Read a BVH file from disk."""
    p = Path(path)
    if not p.is_file():
        raise DataNotFoundError(f"BVH file {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8-sig", errors="strict")  # a UTF-8 byte order mark is skipped
    except UnicodeDecodeError as exc:
        raise BVHParseError(f"not a UTF-8 text file ({exc})", path=str(p)) from exc
    except OSError as exc:  # e.g. no permission to read it
        raise BVHParseError(f"cannot read the file: {exc.strerror or exc}", path=str(p)) from exc
    return parse_bvh(text, path=str(p))


def bvh_forward_kinematics(bvh: BVH, frames=None) -> FK:
    """Global joint positions and rotations for the given frames (all by default)."""
    motion = bvh.motion if frames is None else bvh.motion[np.asarray(frames)]
    T, J = motion.shape[0], len(bvh.joints)
    pos = np.zeros((T, J, 3))
    rot = np.zeros((T, J, 3, 3))
    slices = bvh.channel_slices()
    for i, joint in enumerate(bvh.joints):
        values = motion[:, slices[i]]
        local_t = np.broadcast_to(np.asarray(joint.offset, dtype=np.float64), (T, 3)).copy()
        order, angles = "", []
        for c, name in enumerate(joint.channels):
            if name.endswith("position"):
                local_t[:, "XYZ".index(name[0])] = values[:, c]
            else:
                order += name[0]
                angles.append(values[:, c])
        local_R = (
            euler_to_matrix(np.stack(angles, axis=-1), order) if order else np.broadcast_to(np.eye(3), (T, 3, 3))
        )
        if joint.parent < 0:
            pos[:, i] = local_t
            rot[:, i] = local_R
        else:
            pR = rot[:, joint.parent]
            pos[:, i] = pos[:, joint.parent] + np.einsum("tij,tj->ti", pR, local_t)
            rot[:, i] = pR @ local_R
    ends = {
        i: pos[:, i] + np.einsum("tij,j->ti", rot[:, i], np.asarray(j.end_site))
        for i, j in enumerate(bvh.joints)
        if j.end_site is not None
    }
    return FK(pos, rot, ends)
