"""One normalized kinematic model for a sequence (Chu et al., step 7: averaged lengths and radii).

Lengths are medians over the frames with a posture: the torso (pelvis to chest), the head
(chest to head centre), and each limb's whole length (root-bend-tip). Where a limb is split
is only known in frames where it is bent, so the upper fraction of a limb is the median over
frames bent by at least ``min_bend_deg``; a limb never bent that much gets the human
proportion (``DEFAULT_UPPER_FRACTION``) and a warning. With ``symmetric=True`` both arms (and
both legs) share their lengths, radii and mirrored offsets, as a human's do.

Frames whose torso, head or limb lengths are off the sequence's median by more than
``outlier_tolerance`` (relative) are outliers (a limb mistaken for another, a leg cut at the
crotch): ``outliers`` names them so that the sequence pass fills them like fused frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import TopologyNotFoundError
from ..kinematics.model import KinematicModel
from ..kinematics.posture import BODIES, Posture

__all__ = ["DEFAULT_UPPER_FRACTION", "frame_lengths", "normalized_model", "outliers"]

DEFAULT_UPPER_FRACTION = {"arm": 0.42, "leg": 0.5}
"""Upper arm / shoulder-to-hand-end and thigh / hip-to-ankle of Drillis and Contini's segment table
(upper arm 0.186, forearm 0.146, hand 0.108, thigh 0.245, shin 0.246 of stature): an arm's curve
runs to the end of the hand, a leg's to the ankle (the foot is cut off as an end effector)."""

_LIMBS = ("arm1", "arm2", "leg1", "leg2")


def frame_lengths(P: Posture) -> np.ndarray:
    """(6,): torso, head, and the four limbs' root-bend-tip lengths of one frame (mm)."""
    out = [np.linalg.norm(P.chest - P.pelvis), np.linalg.norm(P.head_centre - P.chest)]
    for lab in _LIMBS:
        lp = P.limb(lab)
        out.append(np.linalg.norm(lp.bend - lp.root) + np.linalg.norm(lp.tip - lp.bend))
    return np.asarray(out, dtype=np.float64)


def outliers(postures: Sequence[Posture | None], *, tolerance: float = 0.35) -> list[int]:
    """Frames whose body lengths are off the sequence's medians by more than ``tolerance``."""
    idx = [t for t, P in enumerate(postures) if P is not None]
    if len(idx) < 3:
        return []
    L = np.stack([frame_lengths(postures[t]) for t in idx])
    med = np.median(L, axis=0)
    bad = np.any(np.abs(L - med) > tolerance * med, axis=1)
    return [t for t, b in zip(idx, bad, strict=True) if b]


def _pooled(values: dict[str, list[float]], keys: Sequence[str], symmetric: bool) -> dict[str, float]:
    if symmetric:
        both = [v for k in keys for v in values[k]]
        m = float(np.median(both)) if both else float("nan")
        return dict.fromkeys(keys, m)
    return {k: float(np.median(values[k])) if values[k] else float("nan") for k in keys}


def normalized_model(
    postures: Sequence[Posture | None],
    *,
    symmetric: bool = True,
    min_bend_deg: float = 15.0,
    arm1_side: str | None = None,
) -> tuple[KinematicModel, tuple[str, ...]]:
    """The sequence's model from its label-consistent postures, and warnings."""
    good = [P for P in postures if P is not None]
    if not good:
        raise TopologyNotFoundError(
            "no frame of the sequence has a posture (five limbs at a chest and a pelvis), so there is no "
            "model to build; check the volumes (nssjax.run on one frame shows what NSS finds)"
        )
    warnings: list[str] = []
    L = np.stack([frame_lengths(P) for P in good])
    total = {lab: L[:, 2 + i].tolist() for i, lab in enumerate(_LIMBS)}
    frac: dict[str, list[float]] = {lab: [] for lab in _LIMBS}
    for P in good:
        for lab in _LIMBS:
            lp = P.limb(lab)
            up, lo = np.linalg.norm(lp.bend - lp.root), np.linalg.norm(lp.tip - lp.bend)
            if lp.bent and lp.bend_angle_deg >= min_bend_deg and up + lo > 0:
                frac[lab].append(float(up / (up + lo)))
    totals = {**_pooled(total, ("arm1", "arm2"), symmetric), **_pooled(total, ("leg1", "leg2"), symmetric)}
    fracs = {**_pooled(frac, ("arm1", "arm2"), symmetric), **_pooled(frac, ("leg1", "leg2"), symmetric)}
    for lab in _LIMBS:
        if not np.isfinite(fracs[lab]):
            kind = lab[:3]
            fracs[lab] = DEFAULT_UPPER_FRACTION[kind]
            warnings.append(
                f"{lab} is never bent by {min_bend_deg:g} degrees or more in this sequence, so where it bends "
                f"is unknown: split at the human proportion {fracs[lab]:g}"
            )

    B = len(BODIES)
    lengths = np.zeros(B)
    lengths[0] = float(np.median(L[:, 0]))
    lengths[1] = float(np.median(L[:, 1]))
    for i, lab in enumerate(_LIMBS):
        lengths[2 + 2 * i] = fracs[lab] * totals[lab]
        lengths[3 + 2 * i] = (1.0 - fracs[lab]) * totals[lab]

    # radii: medians of the frames' fitted radii (NaN where a body had no voxels)
    R = np.stack([P.radii for P in good])
    radii = np.array([np.nanmedian(R[:, b]) if np.any(np.isfinite(R[:, b])) else np.nan for b in range(B)])
    if symmetric:
        for a, b in ((2, 4), (3, 5), (6, 8), (7, 9)):
            col = np.concatenate([R[:, a], R[:, b]])
            if np.any(np.isfinite(col)):
                radii[a] = radii[b] = float(np.nanmedian(col))
    missing = ~np.isfinite(radii)
    if np.any(missing):
        radii[missing] = 0.15 * lengths[missing]
        warnings.append(f"no voxels to measure the radius of {[BODIES[b] for b in np.flatnonzero(missing)]}")

    # offsets of the limb roots on the torso, in the torso frame (relative to the pelvis)
    offsets = np.zeros((B, 3))
    offsets[1] = (0.0, 0.0, lengths[0])
    roots = {lab: np.stack([P.global_rotations[0].T @ (P.limb(lab).root - P.pelvis) for P in good]) for lab in _LIMBS}
    for a, b in (("arm1", "arm2"), ("leg1", "leg2")):
        ra, rb = np.median(roots[a], axis=0), np.median(roots[b], axis=0)
        if symmetric:  # arm1's root is on the torso's -Y side (X = Z x (arm1 - arm2)), arm2's on +Y
            both = np.concatenate([roots[a] * (1, -1, 1), roots[b]])
            m = np.median(both, axis=0)
            ra, rb = m * (1, -1, 1), m
        offsets[BODIES.index(f"{a}_upper")] = ra
        offsets[BODIES.index(f"{b}_upper")] = rb
    for i in range(4):
        offsets[3 + 2 * i] = (0.0, 0.0, lengths[2 + 2 * i])
    return KinematicModel(lengths=lengths, radii=radii, offsets=offsets, arm1_side=arm1_side), tuple(warnings)
