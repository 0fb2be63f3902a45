"""Whether a posture has a human's proportions: the check ``nssjax.run`` applies before it keeps
a frame's posture. Limbs fused to the body (hands on the thighs or hips) break the tree into
branches that NSS, or the retry's pruning and merging, can join into five limbs at two nodes
with the chest and the pelvis swapped: the "legs" are then arms, the "head" a leg's stub
(131_01 at 25 mm: legs of 240-460 mm beside a 360-400 mm torso). ``LEG_TO_TORSO`` was chosen by
leave-one-clip-out (``experiments/eval_proportions.py``, ``experiments/results/proportions.md``)."""

from __future__ import annotations

import numpy as np

from .body import LEG_TO_HEAD, LEG_TO_TORSO, LIMBS4
from .posture import Posture, frame_lengths

__all__ = ["LEG_TO_HEAD", "LEG_TO_TORSO", "human_proportions"]


def human_proportions(
    body: Posture, *, leg_to_head: float = LEG_TO_HEAD, leg_to_torso: float = LEG_TO_TORSO
) -> str | None:
    """Why a posture is not a human's (None: it is): the head (chest to head centre) must be its
    shortest part, each leg at least ``leg_to_head`` times the head and ``leg_to_torso`` times
    the torso, and each leg must hold more voxels than either arm (a thigh's cross-section is
    about three times an upper arm's). Arms the frame does not see from the shoulder are left
    out of the lengths; the legs of a frame whose thighs merge (``Posture.hips_seen`` False) are
    taken from the raised hips."""
    torso, head, *limbs = (float(x) for x in frame_lengths(body, measured=False))
    length = {k: v for k, v in zip(LIMBS4, limbs, strict=True) if np.isfinite(v)}  # arms not seen: NaN
    legs = min(length["leg1"], length["leg2"])
    voxels = {lp.label: lp.n_points for lp in body.limbs if lp.label != "head"}
    thin_leg = min(voxels["leg1"], voxels["leg2"]) <= max(voxels["arm1"], voxels["arm2"])
    if head > min(torso, *length.values()) or legs < leg_to_head * head or legs < leg_to_torso * torso or thin_leg:
        parts = ", ".join(f"{k} {v:.0f} mm ({voxels[k]} voxels)" for k, v in length.items())
        return (
            f"its proportions are not a human's (head {head:.0f} mm, torso {torso:.0f}, {parts}): the head must be the "
            f"shortest part, each leg at least {leg_to_head:g} x the head and {leg_to_torso:g} x the torso and hold "
            "more voxels than either arm; limbs touching the body joined into a wrong tree"
        )
    return None
