"""MuJoCo MJCF for a :class:`~nssjax.sim.retarget.Humanoid`.

One body per segment with one capsule (the segment's bone, ``RADII`` or the given radii),
mass from the capsule's volume at ``density`` (1050 kg/m^3 by default, the mean of Dempster's
segment densities; MuJoCo integrates the capsule itself, so ``body_mass`` equals
``capsule_mass``). Each actuated segment has three hinges in its hinge order, composed
intrinsically (MuJoCo applies a body's joints in the order listed, as BVH channels are) so
that ``euler_to_matrix(degrees(q), order)`` is the segment's rotation relative to its parent.
Each hinge has a position actuator (``kp``) and a velocity actuator (``kv``, its control the
target velocity): a PD controller with velocity feed-forward, gains set per hinge from its
joint-space inertia at the rest pose for a natural frequency ``frequency_hz`` and damping
ratio ``damping_ratio``. Integrator ``implicitfast`` (actuator damping implicit). Bodies do
not collide with each other, only with the floor (``contype`` 1, ``conaffinity`` 2; floor the
reverse). The fixed-base upper body uses MuJoCo's gravity compensation (``gravcomp="1"``) by
default: the paper's Adonis held its arms up with its motors as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from ..constraints import Real, validate
from ..errors import InvalidInputError, NssjaxError
from .retarget import Humanoid, Segment

__all__ = ["SimSettings", "build_mjcf", "load_model", "capsule_mass", "require_mujoco", "DENSITY"]

DENSITY = 1050.0
"""kg/m^3: human soft tissue and bone together (Dempster's segments span 1000-1110)."""


def require_mujoco():
    """The ``mujoco`` module, or an error saying how to install it."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise NssjaxError(
            "simulation needs MuJoCo, an optional dependency: pip install 'nssjax[sim]' (or pip install mujoco)"
        ) from exc
    return mujoco


@dataclass(frozen=True)
class SimSettings:
    """Physics and controller settings; validated on construction."""

    timestep: float = 0.002  # s
    density: float = DENSITY  # kg/m^3
    frequency_hz: float = 20.0  # PD natural frequency per hinge
    damping_ratio: float = 1.0
    armature: float = 0.005  # kg m^2 per hinge (rotor inertia; keeps light hinges stiff enough)
    gravity: float = 9.81  # m/s^2, along -Z
    gravity_compensation: bool | None = None  # default: on for the fixed base, off for the floating body

    _constraints = {
        **dict.fromkeys(("timestep", "density", "frequency_hz", "damping_ratio"), Real(0.0, lo_open=True)),
        **dict.fromkeys(("armature", "gravity"), Real(0.0)),
    }

    def __post_init__(self):
        validate(self)
        if self.timestep > 0.02:
            raise InvalidInputError(f"SimSettings.timestep {self.timestep} s is too coarse for the PD loop (<= 0.02)")
        if 2 * math.pi * self.frequency_hz * self.timestep > 0.5:
            raise InvalidInputError(
                f"SimSettings: frequency_hz {self.frequency_hz} is too stiff for timestep {self.timestep} s "
                f"(2 pi f dt must stay <= 0.5); lower one of them"
            )

    def gravcomp(self, hum: Humanoid) -> bool:
        return (not hum.floating) if self.gravity_compensation is None else bool(self.gravity_compensation)


def capsule_mass(seg: Segment, density: float = DENSITY) -> float:
    """kg: a capsule of the segment's bone length and radius at ``density``."""
    r, L = seg.radius, seg.length
    return float(density * (math.pi * r * r * L + 4.0 / 3.0 * math.pi * r**3))


def _v(x) -> str:
    return " ".join(f"{float(a):.6g}" for a in x)


def build_mjcf(hum: Humanoid, settings: SimSettings | None = None, *, gains: tuple | None = None) -> str:
    """The MJCF text of the humanoid. ``gains``: (kp, kv) per hinge; default from the inertia."""
    s = settings or SimSettings()
    if gains is None:
        gains = _gains(hum, s)
    kp, kv = (np.asarray(g, dtype=np.float64) for g in gains)
    if kp.shape != (hum.n_hinges,) or kv.shape != (hum.n_hinges,):
        raise InvalidInputError(f"gains must be two arrays of {hum.n_hinges} values, got {kp.shape}, {kv.shape}")
    comp = ' gravcomp="1"' if s.gravcomp(hum) else ""
    children: list[list[int]] = [[] for _ in hum.segments]
    for i, seg in enumerate(hum.segments):
        if seg.parent >= 0:
            children[seg.parent].append(i)
    lines = [
        f"<mujoco model={quoteattr('nssjax humanoid ' + (hum.source or ''))}>",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{s.timestep:g}" integrator="implicitfast" gravity="0 0 {-s.gravity:g}"/>',
        "  <default>",
        f'    <joint type="hinge" armature="{s.armature:g}" limited="false"/>',
        f'    <geom type="capsule" density="{s.density:g}" contype="1" conaffinity="2" rgba="0.8 0.6 0.4 1"/>',
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 -3 4" dir="0 0.6 -0.8"/>',
    ]
    if hum.floating:
        lines.append(
            '    <geom name="floor" type="plane" size="20 20 0.1" contype="2" conaffinity="1" rgba="0.5 0.5 0.5 1"/>'
        )
    hinge = iter(range(hum.n_hinges))
    actuators = []

    def body(i: int, depth: int) -> None:
        seg = hum.segments[i]
        pad = "  " * depth
        origin = np.asarray(seg.origin)
        pos = origin + hum.shift if seg.parent < 0 else origin - np.asarray(hum.segments[seg.parent].origin)
        lines.append(f'{pad}<body name="{seg.name}" pos="{_v(pos)}"{comp}>')
        if seg.parent < 0 and hum.floating:
            lines.append(f'{pad}  <freejoint name="root"/>')
        elif seg.parent >= 0 and seg.hinges:
            for axis in seg.hinges:
                name = f"{seg.name}_{axis.lower()}"
                vec = np.eye(3)["XYZ".index(axis)]
                lines.append(f'{pad}  <joint name="{name}" axis="{_v(vec)}"/>')
                h = next(hinge)
                actuators.append(f'    <position name="{name}" joint="{name}" kp="{kp[h]:.6g}"/>')
                actuators.append(f'    <velocity name="{name}_vel" joint="{name}" kv="{kv[h]:.6g}"/>')
        a, b = (np.asarray(p) - origin for p in seg.capsule)
        if np.linalg.norm(b - a) < 1e-9:  # a degenerate bone: a ball
            lines.append(f'{pad}  <geom name="{seg.name}" type="sphere" pos="{_v(a)}" size="{seg.radius:.6g}"/>')
        else:
            lines.append(f'{pad}  <geom name="{seg.name}" fromto="{_v(a)} {_v(b)}" size="{seg.radius:.6g}"/>')
        for c in children[i]:
            body(c, depth + 1)
        lines.append(f"{pad}</body>")

    body(0, 2)
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    lines.extend(actuators)
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def load_model(xml: str):
    """Compile MJCF text into a ``mujoco.MjModel`` (errors as ``NssjaxError``)."""
    mujoco = require_mujoco()
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise NssjaxError(f"MuJoCo rejected the generated model: {exc}") from exc


def _gains(hum: Humanoid, s: SimSettings) -> tuple[np.ndarray, np.ndarray]:
    """kp = w^2 M_ii, kv = 2 zeta w M_ii per hinge, M the joint-space inertia at the rest pose."""
    mujoco = require_mujoco()
    H = hum.n_hinges
    model = load_model(build_mjcf(hum, s, gains=(np.ones(H), np.ones(H))))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    if hasattr(data, "qM"):  # MuJoCo 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, M, data.qM)
    else:  # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, M)
    names = hum.hinge_names()
    dof = [model.jnt_dofadr[model.joint(n).id] for n in names]
    m_ii = np.diag(M)[dof]
    w = 2 * math.pi * s.frequency_hz
    return w * w * m_ii, 2 * s.damping_ratio * w * m_ii
