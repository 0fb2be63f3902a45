"""Writing Biovision BVH files: ``write_bvh`` stores joints depth first, the order a BVH file
implies; ``bvh_from_rotations`` builds a BVH from a skeleton and per-frame local rotation
matrices."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from jaxtyping import Float

from ...errors import InvalidInputError
from ...kinematics.rotations import _order, matrix_to_euler, unwrap_euler
from ..atomic import atomic_open
from .parse import _CHANNELS, BVH, BVHJoint

__all__ = ["bvh_from_rotations", "format_bvh", "write_bvh"]


def _depth_first(parents: list[int], what: str) -> list[int]:
    """Joint indices in depth-first pre-order from the single root (children in index order)."""
    J = len(parents)
    roots = [i for i, p in enumerate(parents) if p < 0]
    if len(roots) != 1:
        raise InvalidInputError(f"{what}: a BVH skeleton has exactly one root (parent -1), found {len(roots)}")
    bad = [i for i, p in enumerate(parents) if p >= J or p == i]
    if bad:
        raise InvalidInputError(f"{what}: joints {bad} have parents outside 0..{J - 1} or are their own parent")
    children: list[list[int]] = [[] for _ in range(J)]
    for i, p in enumerate(parents):
        if p >= 0:
            children[p].append(i)
    order, stack = [], [roots[0]]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children[i]))
    if len(order) != J:
        missing = sorted(set(range(J)) - set(order))
        raise InvalidInputError(f"{what}: joints {missing} are not connected to the root (a cycle in the parents?)")
    return order


def _check_name(name, what: str) -> str:
    if not isinstance(name, str) or not name or any(c.isspace() for c in name) or name in ("{", "}"):
        raise InvalidInputError(f"{what}: joint name {name!r} must be a non-empty word without spaces")
    return name


def _check_for_writing(bvh: BVH) -> list[int]:
    if not isinstance(bvh, BVH):
        raise InvalidInputError(f"write_bvh needs a nssjax.io.bvh.BVH, got {type(bvh).__name__}")
    if not bvh.joints:
        raise InvalidInputError("the BVH has no joints")
    names = [_check_name(j.name, "BVH") for j in bvh.joints]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InvalidInputError(f"joint names must be unique, repeated: {dup}")
    for j in bvh.joints:
        values = [*j.offset, *(j.end_site or ())]
        if len(j.offset) != 3 or (j.end_site is not None and len(j.end_site) != 3):
            raise InvalidInputError(f"joint {j.name!r}: OFFSET and End Site need 3 numbers each")
        if not np.all(np.isfinite(np.asarray(values, dtype=np.float64))):
            raise InvalidInputError(f"joint {j.name!r}: OFFSET or End Site is not finite")
        if any(c not in _CHANNELS for c in j.channels) or len(set(j.channels)) != len(j.channels):
            raise InvalidInputError(f"joint {j.name!r}: channels {j.channels} must be distinct names from {_CHANNELS}")
    order = _depth_first([j.parent for j in bvh.joints], "BVH")
    n_channels = sum(len(j.channels) for j in bvh.joints)
    motion = np.asarray(bvh.motion)
    if motion.ndim != 2 or motion.shape[1] != n_channels:
        raise InvalidInputError(f"motion must have shape (frames, {n_channels}) for these channels, got {motion.shape}")
    finite = np.isfinite(motion).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise InvalidInputError(f"motion has NaN or infinite values in {bad.size} frames (first: {bad[:10].tolist()})")
    ft = bvh.frame_time
    if isinstance(ft, bool) or not isinstance(ft, (int, float, np.floating)) or not (np.isfinite(ft) and ft > 0):
        raise InvalidInputError(f"frame_time must be a positive number of seconds, got {ft!r}")
    return order


def format_bvh(bvh: BVH, *, precision: int = 6) -> str:
    """The text of a BVH file: offsets and motion with ``precision`` decimals, tab-indented."""
    if isinstance(precision, bool) or not isinstance(precision, (int, np.integer)) or not 0 <= precision <= 15:
        raise InvalidInputError(f"precision must be an integer number of decimals 0..15, got {precision!r}")
    order = _check_for_writing(bvh)
    num = f"{{:.{int(precision)}f}}"

    def fmt(values) -> str:
        return " ".join(num.format(v) for v in np.round(np.asarray(values, dtype=np.float64), precision) + 0.0)

    children: dict[int, list[int]] = {i: [] for i in range(len(bvh.joints))}
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    lines = ["HIERARCHY"]
    # depth first with a stack (a deep chain would overflow Python's recursion limit): ("open", i,
    # depth) writes a joint's header and schedules its children, then ("close", i, depth) its end
    stack: list[tuple[bool, int, int]] = [(True, order[0], 0)]
    while stack:
        opening, i, depth = stack.pop()
        j, pad = bvh.joints[i], "\t" * depth
        if opening:
            lines.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
            lines.append(pad + "{")
            lines.append(f"{pad}\tOFFSET {fmt(j.offset)}")
            lines.append(f"{pad}\tCHANNELS {len(j.channels)}" + "".join(" " + c for c in j.channels))
            stack.append((False, i, depth))
            stack.extend((True, c, depth + 1) for c in reversed(children[i]))
            continue
        if j.end_site is not None:
            lines.extend([f"{pad}\tEnd Site", pad + "\t{", f"{pad}\t\tOFFSET {fmt(j.end_site)}", pad + "\t}"])
        lines.append(pad + "}")
    slices = bvh.channel_slices()
    columns = np.concatenate([np.arange(slices[i].start, slices[i].stop) for i in order]).astype(np.int64)
    motion = np.round(np.asarray(bvh.motion, dtype=np.float64)[:, columns], precision) + 0.0
    lines += ["MOTION", f"Frames: {motion.shape[0]}", f"Frame Time: {float(bvh.frame_time)!r}"]
    row = " ".join([f"%.{int(precision)}f"] * motion.shape[1])
    lines += [row % tuple(r) for r in motion.tolist()]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | os.PathLike, bvh: BVH, *, precision: int = 6) -> Path:
    """Write ``bvh`` to ``path`` atomically (a reader never sees a partial file); returns the path.

    Joints are written depth first (children in index order), so ``read_bvh`` gives them back
    in that order; a BVH read from a file is already in it. Numbers get ``precision`` decimals.
    Refuses to overwrite the file ``bvh`` was read from; an output path whose folder is missing
    or unwritable, or that names a folder, raises InvalidInputError and leaves any file there intact.
    """
    try:
        target = Path(path)
        if "\0" in os.fspath(target):
            raise ValueError("embedded null byte")
        source = Path(bvh.path) if isinstance(bvh, BVH) and bvh.path is not None else None
        same = source is not None and (
            target.resolve() == source.resolve()
            or (target.exists() and source.exists() and os.path.samefile(target, source))
        )
    except (TypeError, ValueError, OSError) as exc:  # e.g. an embedded NUL byte, a non-path object
        raise InvalidInputError(f"malformed output path {path!r}: {exc}") from exc
    if same:
        raise InvalidInputError(
            f"refusing to overwrite {target}: it is the file this BVH was read from; write to a new path"
        )
    text = format_bvh(bvh, precision=precision)
    try:
        with atomic_open(target, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as exc:  # e.g. a parent "folder" that is a file, a full disk, a name too long
        raise InvalidInputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    except ValueError as exc:
        if isinstance(exc, InvalidInputError):  # check_output_path's own messages
            raise
        raise InvalidInputError(f"malformed output path {path!r}: {exc}") from exc
    return target


def bvh_from_rotations(
    names,
    parents,
    offsets: Float[np.ndarray, "J 3"],
    root_positions: Float[np.ndarray, "T 3"],
    local_rotations: Float[np.ndarray, "T J 3 3"],
    frame_time: float,
    channel_order: str = "ZXY",
    end_sites=None,
) -> BVH:
    """A BVH from a skeleton and per-frame local rotations, ready for ``write_bvh``.

    ``parents[j]`` indexes ``names`` (-1 for the one root); ``offsets[j]`` is joint j's offset
    from its parent in its parent's frame (file units, e.g. mm); ``local_rotations[t, j]`` is
    joint j's rotation relative to its parent (the root's: relative to the world), so that a
    global rotation is ``G[parent] @ local``. The root gets ``Xposition Yposition Zposition``
    channels (``root_positions``, which replace its offset, as BVH readers do) and three
    rotation channels in ``channel_order``; every other joint three rotation channels. Angles
    are converted with ``nssjax.kinematics.rotations.matrix_to_euler`` and unwrapped over
    frames (no 360 jumps). ``end_sites`` maps joint names to End Site offsets (in that joint's
    frame). Joints are put in depth-first order (``bvh.index(name)`` finds them).
    """
    _order(channel_order)
    if isinstance(frame_time, bool) or not isinstance(frame_time, (int, float, np.floating)):
        raise InvalidInputError(f"frame_time must be a positive number of seconds, got {frame_time!r}")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise InvalidInputError(f"frame_time must be a positive number of seconds, got {frame_time!r}")
    names = [_check_name(n, "bvh_from_rotations") for n in names]
    J = len(names)
    if J == 0:
        raise InvalidInputError("bvh_from_rotations needs at least one joint")
    if len(set(names)) != J:
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InvalidInputError(f"joint names must be unique, repeated: {dup}")
    par = np.asarray(parents)
    if par.shape != (J,) or not np.issubdtype(par.dtype, np.integer):
        raise InvalidInputError(f"parents must be {J} integers (one per name), got shape {par.shape} {par.dtype}")
    order = _depth_first(par.tolist(), "bvh_from_rotations")
    off = np.asarray(offsets, dtype=np.float64)
    if off.shape != (J, 3) or not np.all(np.isfinite(off)):
        raise InvalidInputError(f"offsets must be finite with shape ({J}, 3), got {off.shape}")
    R = np.asarray(local_rotations, dtype=np.float64)
    if R.ndim != 4 or R.shape[1:] != (J, 3, 3):
        raise InvalidInputError(f"local_rotations must have shape (T, {J}, 3, 3), got {R.shape}")
    T = R.shape[0]
    pos = np.asarray(root_positions, dtype=np.float64)
    if pos.shape != (T, 3) or not np.all(np.isfinite(pos)):
        raise InvalidInputError(f"root_positions must be finite with shape ({T}, 3), one per frame, got {pos.shape}")
    ends = dict(end_sites or {})
    unknown = sorted(set(ends) - set(names))
    if unknown:
        raise InvalidInputError(f"end_sites names joints that do not exist: {unknown}")
    end_arr = {}
    for name, value in ends.items():
        v = np.asarray(value, dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"end site of {name!r} must be 3 finite numbers, got {value!r}")
        end_arr[name] = tuple(float(x) for x in v)
    euler = unwrap_euler(matrix_to_euler(R, channel_order), axis=0) if T else np.zeros((0, J, 3))
    new_index = {old: k for k, old in enumerate(order)}
    rot_channels = tuple(f"{a}rotation" for a in channel_order)
    joints, columns = [], []
    for old in order:
        is_root = par[old] < 0
        channels = (("Xposition", "Yposition", "Zposition") if is_root else ()) + rot_channels
        joints.append(
            BVHJoint(
                names[old],
                -1 if is_root else new_index[int(par[old])],
                tuple(float(x) for x in off[old]),  # type: ignore[arg-type]
                channels,
                end_arr.get(names[old]),  # type: ignore[arg-type]
            )
        )
        if is_root:
            columns.append(pos)
        columns.append(euler[:, old])
    motion = np.concatenate(columns, axis=1)
    return BVH(tuple(joints), float(frame_time), motion)
