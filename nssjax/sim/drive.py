"""Drive the simulated humanoid with a motion and report how well it follows.

The motion's frames become hinge targets (``retarget.joint_targets``), interpolated to every
physics step with monotone cubic (PCHIP) interpolation of the unwrapped angles, which also
gives the target velocities the velocity actuators track. The floating root is not actuated
(no balance controller): it starts at the motion's first root pose and velocity and is left to
the contacts. Per physics step the simulation records hinge angles and segment poses; the
report gives per joint (segment) the RMS of the rotation angle between the simulated and the
target rotation relative to the parent, in degrees. *Stable*: no NaN, no MuJoCo
bad-acceleration warning, no hinge faster than ``MAX_SPEED``; an unstable run stops there and
says when. *Upright* (floating body): the torso axis stays within ``UPRIGHT_DEG`` of vertical
and the pelvis above half its target height; a body that does not has *fallen*, and the result
says when and why. A clip longer than ``MAX_STEPS`` physics steps is refused before anything is
allocated (a damaged frame time), as is a stretch shorter than two steps.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jaxtyping import Float

from .._progress import progress
from ..errors import InvalidInputError
from ..io.atomic import atomic_open, atomic_path
from ..io.bvh import BVH, read_bvh
from .mjcf import SimSettings, build_mjcf, capsule_mass, load_model, require_mujoco
from .retarget import Humanoid, Targets, joint_targets, map_hierarchy

__all__ = ["SimResult", "simulate", "save_result", "as_bvh", "MAX_SPEED", "UPRIGHT_DEG", "MAX_STEPS"]

MAX_SPEED = 200.0  # rad/s: a hinge faster than this has blown up
UPRIGHT_DEG = 45.0
MAX_STEPS = 500_000
"""Most physics steps one run records (1000 s at 2 ms; about 1.2 GB of trajectories)."""


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated run: what was asked, what happened, and the verdict."""

    humanoid: Humanoid
    xml: str
    settings: SimSettings
    hinge_names: list[str]
    segment_names: list[str]
    times: Float[np.ndarray, " N"]
    target_angles: Float[np.ndarray, "N H"]  # rad
    angles: Float[np.ndarray, "N H"]  # rad, simulated
    positions: Float[np.ndarray, "N S 3"]  # segment origins, m, simulated
    target_positions: Float[np.ndarray, "N S 3"]  # the model at the target pose
    joint_error_deg: Float[np.ndarray, "N A"]  # per actuated segment (joint_names)
    joint_names: list[str]
    stable: bool
    message: str
    unstable_at: float | None = None
    upright: bool | None = None
    max_tilt_deg: float | None = None
    masses: dict[str, float] = field(default_factory=dict)
    fell_at: float | None = None  # s: when the floating body first left upright
    fall: str = ""  # why: the torso's tilt or the pelvis's drop

    @property
    def ok(self) -> bool:
        """Stable, and for the floating body upright throughout (what ``nssjax simulate`` exits 0 on)."""
        return self.stable and self.upright is not False

    @property
    def rms_deg(self) -> dict[str, float]:
        e = self.joint_error_deg
        return {
            n: float(np.sqrt(np.mean(e[:, k] ** 2))) if len(e) else float("nan") for k, n in enumerate(self.joint_names)
        }

    def report(self) -> str:
        lines = [f"{'joint':<14} {'RMS error':>10}  {'max':>7}"]
        e = self.joint_error_deg
        for k, (n, r) in enumerate(self.rms_deg.items()):
            lines.append(f"{n:<14} {r:9.2f}°  {float(e[:, k].max()) if len(e) else float('nan'):6.1f}°")
        lines.append(
            f"simulated {self.times[-1] if len(self.times) else 0:.2f} s at {self.settings.timestep * 1e3:g} ms "
            f"steps, {sum(self.masses.values()):.1f} kg: {'stable' if self.stable else 'UNSTABLE'}"
            + ("" if self.stable else f" at {self.unstable_at:.3f} s ({self.message})")
        )
        if self.upright is not None:
            fell = f"fell at {self.fell_at:.3f} s: {self.fall}; " if self.fell_at is not None else ""
            lines.append(
                f"upright: {'yes' if self.upright else 'no'} ({fell}largest torso tilt {self.max_tilt_deg:.0f}°)"
            )
        return "\n".join(lines)


def as_bvh(source) -> BVH:
    """A BVH from a BVH, a path, or anything with ``to_bvh(path)`` (an ``nssjax.Motion``)."""
    if isinstance(source, BVH):
        return source
    if isinstance(source, (str, os.PathLike)):
        return read_bvh(source)
    if hasattr(source, "to_bvh"):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "motion.bvh"
            source.to_bvh(path)
            bvh = read_bvh(path)
        return BVH(bvh.joints, bvh.frame_time, bvh.motion, None)
    raise InvalidInputError(f"simulate needs a BVH, a BVH file or a Motion, got {type(source).__name__}")


def _interpolate(tg: Targets, t: np.ndarray):
    from scipy.interpolate import PchipInterpolator
    from scipy.spatial.transform import Rotation, Slerp

    ang = PchipInterpolator(tg.times, tg.angles, axis=0)
    pos = PchipInterpolator(tg.times, tg.root_position, axis=0)
    rot = Slerp(tg.times, Rotation.from_quat(tg.root_quaternion[:, [1, 2, 3, 0]]))
    r = rot(t)
    q = r.as_quat()[:, [3, 0, 1, 2]]
    dt = 1e-3
    r2 = rot(np.clip(t + dt, tg.times[0], tg.times[-1]))
    r1 = rot(np.clip(t - dt, tg.times[0], tg.times[-1]))
    span = np.clip(t + dt, tg.times[0], tg.times[-1]) - np.clip(t - dt, tg.times[0], tg.times[-1])
    omega_local = (r1.inv() * r2).as_rotvec() / span[:, None]  # body-frame angular velocity
    return ang(t), ang.derivative()(t), pos(t), pos.derivative()(t), q, omega_local


def _tilt_deg(xmat: np.ndarray, axis_local: np.ndarray) -> np.ndarray:
    v = xmat @ axis_local
    return np.degrees(np.arccos(np.clip(v[..., 2] / np.linalg.norm(v, axis=-1), -1, 1)))


def _rel_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    c = (np.einsum("...ij,...ij->...", Ra, Rb) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def simulate(
    source,
    *,
    upper_body: bool = False,
    settings: SimSettings | None = None,
    unit_mm: float | None = None,
    up: str | None = None,
    radii: dict[str, float] | None = None,
    max_seconds: float | None = None,
    show_progress: bool = False,
) -> SimResult:
    """Build the humanoid for a motion, drive it at the physics time step, record and judge.

    ``source``: a BVH, a BVH file or an ``nssjax.Motion``. ``upper_body``: the fixed-base
    Adonis-like upper body instead of the floating full body. ``max_seconds``: simulate only
    the clip's beginning. ``unit_mm``, ``up``, ``radii``: see :func:`map_hierarchy`.
    """
    mujoco = require_mujoco()
    s = settings or SimSettings()
    bvh = as_bvh(source)
    duration, n = _step_count(bvh, s, max_seconds)
    hum = map_hierarchy(bvh, upper_body=upper_body, unit_mm=unit_mm, up=up, radii=radii)
    xml = build_mjcf(hum, s)
    model = load_model(xml)
    last = min(bvh.n_frames, int(np.ceil(duration / float(bvh.frame_time) + 1e-9)) + 2)  # the frames needed
    tg = joint_targets(hum, BVH(bvh.joints, bvh.frame_time, bvh.motion[:last], bvh.path))
    t = np.arange(n) * s.timestep
    reference = _interpolate(tg, t)
    run = _drive(mujoco, model, hum, reference, t, show_progress)
    sl = slice(0, run.done)
    act = hum.actuated
    upright, tilt, fell_at, fall = _uprightness(hum, run, t)
    masses = {sg.name: capsule_mass(sg, s.density) for sg in hum.segments}
    return SimResult(
        hum,
        xml,
        s,
        hum.hinge_names(),
        [sg.name for sg in hum.segments],
        t[sl],
        reference[0][sl],
        run.angles[sl],
        run.positions[sl],
        run.target_positions[sl],
        _joint_error_deg(hum, run),
        [hum.segments[i].name for i in act],
        run.stable,
        run.message or "ok",
        run.unstable_at,
        upright,
        tilt,
        masses,
        fell_at,
        fall,
    )


def _step_count(bvh: BVH, s: SimSettings, max_seconds: float | None) -> tuple[float, int]:
    """The seconds to simulate and their physics steps; refuses a clip of one frame, a
    ``max_seconds`` that is no positive number, more than ``MAX_STEPS`` steps or fewer than two."""
    if bvh.n_frames < 2:
        raise InvalidInputError(f"{bvh.path or 'BVH'}: a motion to simulate needs at least two frames")
    where = bvh.path or "BVH"
    if max_seconds is not None and (
        isinstance(max_seconds, bool) or not (np.isfinite(max_seconds) and max_seconds > 0)
    ):
        raise InvalidInputError(f"max_seconds must be a positive number of seconds, got {max_seconds!r}")
    clip = (bvh.n_frames - 1) * float(bvh.frame_time)
    duration = clip if max_seconds is None else min(clip, float(max_seconds))
    n_float = duration / s.timestep + 1.0
    if not n_float <= MAX_STEPS:
        raise InvalidInputError(
            f"{where}: {duration:.6g} s of motion ({bvh.n_frames} frames of {bvh.frame_time:g} s) is "
            f"{n_float:.3g} physics steps of {s.timestep:g} s, more than {MAX_STEPS}; check the file's Frame Time "
            "or simulate a stretch (max_seconds, --seconds)"
        )
    n = int(np.floor(duration / s.timestep + 1e-9)) + 1
    if n < 2:
        raise InvalidInputError(
            f"{where}: {duration:.6g} s is less than one physics step ({s.timestep:g} s); nothing to simulate"
        )
    return duration, n


@dataclass(frozen=True, eq=False)
class _Run:
    """What one drive recorded per physics step; the simulated arrays stay NaN from ``done`` on."""

    angles: Float[np.ndarray, "N H"]  # rad, simulated hinges
    positions: Float[np.ndarray, "N S 3"]  # segment origins, simulated
    rotations: Float[np.ndarray, "N S 3 3"]  # segment rotations, simulated
    target_positions: Float[np.ndarray, "N S 3"]  # the model at the target pose
    target_rotations: Float[np.ndarray, "N S 3 3"]
    stable: bool
    message: str
    unstable_at: float | None
    done: int  # steps recorded


def _drive(mujoco, model, hum: Humanoid, reference: tuple, t: np.ndarray, show_progress: bool) -> _Run:
    """Step the model at each time ``t``, each step tracking the interpolated targets, and record the
    simulated and the target segment poses; stop at the first NaN, bad acceleration or runaway hinge."""
    q_ref, qd_ref, p_ref, v_ref, quat_ref, w_ref = reference
    n = len(t)
    hinges = hum.hinge_names()
    H = len(hinges)
    qadr = np.array([model.jnt_qposadr[model.joint(h).id] for h in hinges], dtype=int)
    vadr = np.array([model.jnt_dofadr[model.joint(h).id] for h in hinges], dtype=int)
    seg_ids = np.array([model.body(sg.name).id for sg in hum.segments])

    def set_pose(d, k: int) -> None:
        if hum.floating:
            d.qpos[:3], d.qpos[3:7] = p_ref[k], quat_ref[k]
            d.qvel[:3], d.qvel[3:6] = v_ref[k], w_ref[k]
        d.qpos[qadr], d.qvel[vadr] = q_ref[k], qd_ref[k]

    data, ref = mujoco.MjData(model), mujoco.MjData(model)
    set_pose(data, 0)
    mujoco.mj_forward(model, data)
    S = len(hum.segments)
    angles, pos, xmat = np.full((n, H), np.nan), np.full((n, S, 3), np.nan), np.full((n, S, 3, 3), np.nan)
    tpos, txmat = np.zeros((n, S, 3)), np.zeros((n, S, 3, 3))
    stable, message, unstable_at, done = True, "", None, n
    bad = mujoco.mjtWarning.mjWARN_BADQACC
    for k in progress(range(n), label="simulate", enabled=show_progress):
        set_pose(ref, k)
        mujoco.mj_kinematics(model, ref)
        tpos[k], txmat[k] = ref.xpos[seg_ids], ref.xmat[seg_ids].reshape(S, 3, 3)
        qpos = data.qpos[qadr]
        problem = ""
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            problem = "NaN in the state"
        elif data.warning[bad].number > 0:
            problem = "MuJoCo reported a bad acceleration (the state was reset)"
        elif np.abs(data.qvel[vadr]).max(initial=0.0) > MAX_SPEED:
            problem = f"a hinge exceeded {MAX_SPEED:g} rad/s"
        if problem:
            stable, message, unstable_at, done = False, problem, float(t[k]), k
            break
        angles[k], pos[k], xmat[k] = qpos, data.xpos[seg_ids], data.xmat[seg_ids].reshape(S, 3, 3)
        data.ctrl[:] = np.ravel(np.stack([q_ref[k], qd_ref[k]], axis=1))  # (position, velocity) per hinge
        mujoco.mj_step(model, data)
    return _Run(angles, pos, xmat, tpos, txmat, stable, message, unstable_at, done)


def _joint_error_deg(hum: Humanoid, run: _Run) -> Float[np.ndarray, "N A"]:
    """Per recorded step and actuated segment, the angle between the simulated and the target
    rotation relative to the parent segment."""
    sl = slice(0, run.done)
    act = hum.actuated
    parents = [hum.segments[i].parent for i in act]
    xmat, txmat = run.rotations, run.target_rotations
    rel_sim = np.swapaxes(xmat[sl][:, parents], -1, -2) @ xmat[sl][:, act]
    rel_ref = np.swapaxes(txmat[sl][:, parents], -1, -2) @ txmat[sl][:, act]
    return _rel_angle_deg(rel_sim, rel_ref)


def _uprightness(hum: Humanoid, run: _Run, t: np.ndarray) -> tuple[bool | None, float | None, float | None, str]:
    """For the floating body: whether it stayed upright (torso within ``UPRIGHT_DEG`` of vertical,
    pelvis above half its target height), its largest tilt, and when and why it first fell;
    ``None``s for the fixed base or a run that recorded nothing."""
    upright = tilt = fell_at = None
    fall = ""
    if hum.floating and run.done > 0:
        sl = slice(0, run.done)
        pos, tpos = run.positions, run.target_positions
        ti = hum.index("torso")
        a, b = (np.asarray(p) for p in hum.segments[ti].capsule)
        tilts = _tilt_deg(run.rotations[sl][:, ti], b - a)
        low = pos[sl][:, 0, 2] < 0.5 * tpos[sl][:, 0, 2]
        tilt = float(tilts.max())
        upright = bool(tilt <= UPRIGHT_DEG and not low.any()) and run.stable
        down = (tilts > UPRIGHT_DEG) | low
        if down.any():
            k = int(np.argmax(down))
            fell_at = float(t[k])
            fall = (
                f"the torso tilted {tilts[k]:.0f}° from vertical (more than {UPRIGHT_DEG:g}°)"
                if tilts[k] > UPRIGHT_DEG
                else f"the pelvis dropped to {pos[k, 0, 2]:.2f} m, below half its target height {tpos[k, 0, 2]:.2f} m"
            )
    return upright, tilt, fell_at, fall


def save_result(result: SimResult, out: str | os.PathLike, *, plot: bool = True) -> dict[str, Path]:
    """Write ``model.xml``, ``trajectory.npz`` and ``tracking.png`` into folder ``out``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"output {out} is an existing file; the output is a folder: name a new or existing one")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(f"cannot create the output folder {out}: {exc.strerror or exc}") from exc
    paths = {"model": out / "model.xml", "trajectory": out / "trajectory.npz"}
    with atomic_open(paths["model"], "w", encoding="utf-8") as fh:
        fh.write(result.xml)
    rms = result.rms_deg
    with atomic_path(paths["trajectory"]) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(
            fh,
            times=result.times,
            hinge_names=np.array(result.hinge_names),
            angles=result.angles,
            target_angles=result.target_angles,
            segment_names=np.array(result.segment_names),
            positions=result.positions,
            target_positions=result.target_positions,
            joint_names=np.array(result.joint_names),
            joint_error_deg=result.joint_error_deg,
            rms_deg=np.array([rms[n] for n in result.joint_names]),
            stable=np.bool_(result.stable),
            unstable_at=np.float64(np.nan if result.unstable_at is None else result.unstable_at),
            upright=np.bool_(bool(result.upright)) if result.upright is not None else np.bool_(False),
            floating=np.bool_(result.humanoid.floating),
            timestep=np.float64(result.settings.timestep),
        )
    if plot:
        from .plot import plot_tracking

        paths["plot"] = plot_tracking(result, out / "tracking.png")
    return paths
