"""Volume to posture (Chu et al., step 6): one frame's skeleton curve to a two-link-limb body.

Assumed topology only: a torso between two branching nodes (or within one) and five limbs. The
stage runs in three steps, one module each: ``kinematics.labelling`` (chest, pelvis, head, arms
and legs, and the limb nodes that are torso), ``kinematics.limbs`` (each limb split at its bend,
an end effector cut off), ``kinematics.assembly`` (segments, body frames, joint angles, voxels
to bodies and radii). The body layout is ``kinematics.body``; the settings
``kinematics.settings.PostureConfig``; the rule that a posture is a human's
``kinematics.proportions``.

The head centre is the mean of the head limb's voxels. Labels are consistent but not semantic:
``arm1`` is the arm of the lower limb index of the curve (or the first of ``limb_order``),
``leg1`` the leg on the same side of the body as ``arm1``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int

from ..errors import InvalidInputError, TopologyNotFoundError
from ..geometry import unit
from ..skeleton.prune import SkeletonCurve
from ..types import frozen
from .assembly import assemble, merged_thighs, raise_hips, raise_merged_hips
from .body import BODIES, BODY_PARENTS, LIMB_LABELS
from .labelling import label_curve
from .limbs import LimbPosture, split_limb
from .settings import PostureConfig

__all__ = [
    "BODIES",
    "BODY_PARENTS",
    "LIMB_LABELS",
    "LimbPosture",
    "Posture",
    "PostureConfig",
    "frame_lengths",
    "posture",
]


@dataclass(frozen=True, eq=False)
class Posture:
    """One frame's posture: labelled limbs, joint positions, body frames, rotations and radii.

    ``bodies[b]`` has parent ``parents[b]`` (``-1``: the torso, the root); ``segments[b]`` is
    its axis from the proximal to the distal joint (mm; the head's runs from the chest node to
    the head centre); ``global_rotations[b]`` its frame (columns X, Y, Z, Z along the axis)
    and ``local_rotations[b]`` the rotation relative to its parent (``R_parent^T R``; the
    torso keeps its global one); ``radii[b]`` the cylinder radius (the head: sphere radius).
    """

    bodies: tuple[str, ...]
    parents: tuple[int, ...]
    segments: Float[np.ndarray, "B 2 3"]
    global_rotations: Float[np.ndarray, "B 3 3"]
    local_rotations: Float[np.ndarray, "B 3 3"]
    radii: Float[np.ndarray, " B"]
    limbs: tuple[LimbPosture, ...]  # in LIMB_LABELS order
    pelvis: Float[np.ndarray, " 3"]  # the pelvis branching node
    chest: Float[np.ndarray, " 3"]  # the chest branching node
    head_centre: Float[np.ndarray, " 3"]
    point_body: Int[np.ndarray, " N"]  # body index of each graph point (-1: unassigned)
    arms_seen: bool = True  # False: the arms leave the torso far below the neck (upper arms against it)
    arm_drop_mm: float = 0.0  # how far below the chest (at the neck) the arms' branching node is
    torso_seen: bool = True  # False: the torso's curve collapsed into one branching node (``_one_node``)
    hips_seen: bool = True  # False: the thighs merge in the hull, the pelvis raised to a human's leg-to-torso ratio

    def body(self, name: str) -> int:
        return self.bodies.index(name)

    def limb(self, label: str) -> LimbPosture:
        return next(lp for lp in self.limbs if lp.label == label)

    def direction(self, name: str) -> Float[np.ndarray, " 3"]:
        """Unit axis of body ``name`` (proximal to distal)."""
        s = self.segments[self.body(name)]
        return unit(s[1] - s[0])

    @property
    def joints(self) -> dict[str, np.ndarray]:
        """Joint positions by name: pelvis, chest, head, and ``<limb>_root/_bend/_tip``."""
        out = {"pelvis": self.pelvis, "chest": self.chest, "head": self.head_centre}
        for lp in self.limbs:
            out[f"{lp.label}_root"], out[f"{lp.label}_tip"] = lp.root, lp.tip
            if lp.label != "head":
                out[f"{lp.label}_bend"] = lp.bend
        return out


def frame_lengths(P: Posture, *, measured: bool = True) -> np.ndarray:
    """(6,): torso, head, and the four limbs' root-bend-tip lengths of one frame (mm); NaN for
    arms the frame does not see from the shoulder (``Posture.arms_seen``) and, with ``measured``,
    for the torso and legs of a frame whose thighs merge (``Posture.hips_seen``: the pelvis there
    is placed by a human's proportion, not measured)."""
    hips = P.hips_seen or not measured
    out = [np.linalg.norm(P.chest - P.pelvis) if hips else np.nan, np.linalg.norm(P.head_centre - P.chest)]
    for lab in LIMB_LABELS[1:]:
        lp = P.limb(lab)
        seen = P.arms_seen if lab.startswith("arm") else hips
        out.append(np.linalg.norm(lp.bend - lp.root) + np.linalg.norm(lp.tip - lp.bend) if seen else np.nan)
    return np.asarray(out, dtype=np.float64)


def posture(
    curve: SkeletonCurve,
    points: Float[np.ndarray, "N 3"],
    config: PostureConfig | None = None,
    *,
    limb_order: tuple[int, int, int, int] | None = None,
) -> Posture:
    """The posture of one frame from its skeleton curve (``Result.skeleton``) and the voxels the
    curve was made from (``Result.embedding.points``, in the curve's ``point_node`` order);
    host-side NumPy.

    ``limb_order = (arm1, arm2, leg1, leg2)`` (indices into ``curve.limbs``) fixes the labels, as
    the sequence pass does to keep them consistent between frames; by default arm1 is the
    lower-indexed arm and leg1 the leg on arm1's side.

    Raises TopologyNotFoundError unless the skeleton curve has five limbs at two branching
    nodes (three at one, two at the other) or at one (the torso's curve collapsed into it).
    """
    if not isinstance(curve, SkeletonCurve):
        raise TopologyNotFoundError(
            f"posture needs a skeleton curve (Result.skeleton), got {type(curve).__name__}: the frame has no curve"
        )
    cfg = PostureConfig() if config is None else config
    if not isinstance(cfg, PostureConfig):
        raise InvalidInputError(f"config must be a PostureConfig, got {type(cfg).__name__}")
    E = np.asarray(curve.euclidean, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    pnode = np.asarray(curve.point_node)
    if pts.ndim != 2 or pts.shape != (len(pnode), 3):
        raise InvalidInputError(
            f"points must be the curve's {len(pnode)} voxels as an (N, 3) array (Result.embedding.points), "
            f"got shape {pts.shape}"
        )
    lab = label_curve(curve, E, pts, pnode, cfg, limb_order)
    pelvis, chest = lab.pelvis, lab.chest

    a1 = split_limb("arm1", lab.arms[0], curve, E, pnode, lab.swallowed, cfg)
    a2 = split_limb("arm2", lab.arms[1], curve, E, pnode, lab.swallowed, cfg)
    side = a1.root - a2.root
    legs = [split_limb("leg", k, curve, E, pnode, lab.swallowed, cfg) for k in lab.legs]
    if limb_order is None and float((legs[0].root - legs[1].root) @ side) < 0:
        legs = legs[::-1]
    l1, l2 = (dataclasses.replace(lg, label=f"leg{i + 1}") for i, lg in enumerate(legs))
    head = split_limb("head", lab.head, curve, E, pnode, lab.swallowed, cfg)
    head_pts = pts[np.isin(pnode, head.nodes)]
    head_centre = head_pts.mean(axis=0) if len(head_pts) else head.tip

    limbs4 = (a1, a2, l1, l2)
    body = assemble(pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, lab.swallowed)
    if cfg.hip_from_crotch:
        raised, limbs4 = raise_hips(pelvis, chest, limbs4, body.radii)
        if raised is not pelvis:
            pelvis = raised
            body = assemble(pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, lab.swallowed)
    head_mm = float(np.linalg.norm(head_centre - chest))
    arms_seen = lab.arms_seen and min(_reach(a1), _reach(a2)) >= cfg.min_arm_to_head * head_mm
    hips_seen = True
    if cfg.merged_thighs and merged_thighs(pelvis, chest, head_mm, limbs4, cfg.merged_leg_to_torso):
        pelvis, limbs4 = raise_merged_hips(pelvis, chest, limbs4, cfg.hip_leg_to_torso)
        hips_seen = False
        body = assemble(pelvis, chest, head_centre, head, limbs4, side, pts, pnode, curve, lab.swallowed)
    body.point_body.flags.writeable = False
    return Posture(
        bodies=BODIES,
        parents=BODY_PARENTS,
        segments=frozen(body.segments, np.float64),
        global_rotations=frozen(body.global_rotations, np.float64),
        local_rotations=frozen(body.local_rotations, np.float64),
        radii=frozen(body.radii, np.float64),
        limbs=tuple(_freeze(lp) for lp in (head, *limbs4)),
        pelvis=frozen(pelvis, np.float64),
        chest=frozen(chest, np.float64),
        head_centre=frozen(head_centre, np.float64),
        point_body=body.point_body,
        arms_seen=bool(arms_seen),
        torso_seen=not lab.one_node,
        hips_seen=hips_seen,
        arm_drop_mm=lab.arm_drop_mm,
    )


def _reach(lp: LimbPosture) -> float:
    return float(np.linalg.norm(lp.bend - lp.root) + np.linalg.norm(lp.tip - lp.bend))


def _freeze(lp: LimbPosture) -> LimbPosture:
    return dataclasses.replace(
        lp, root=frozen(lp.root, np.float64), bend=frozen(lp.bend, np.float64), tip=frozen(lp.tip, np.float64)
    )
