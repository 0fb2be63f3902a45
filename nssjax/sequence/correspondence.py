"""Body parts corresponded between frames (Chu et al., step 7): stable limb labels and sides.

NSS labels a frame's limbs only up to symmetry: which arm is ``arm1`` depends on the order in
which the curve's limbs were found. The sequence pass tracks the labels instead: each frame's
limbs are assigned to the labels of the previously tracked frames whose positions, relative
to the pelvis, they are closer to. Arms and legs swap together: within a frame the posture
already puts ``leg1`` on ``arm1``'s side, and a body that turns between two measured frames
far apart can make one pair's comparison wrong while the other's holds (capsule 131_01 at
25 mm: a 60-degree turn over the 10 frames between two postures swapped the arms alone).
For a chain of frames the greedy choice is optimal (each cost term depends only on one
frame's swap relative to the last), and comparing with a window of earlier frames makes one
bad frame harmless.

``arm1_side`` then tells left from right without a body model: knees bend forward and feet
point forward, so the bent legs' knees and the cut-off feet (``LimbPosture.effector_cut``) vote
on the facing direction, which with the torso frame (X = Z x (arm1 root - arm2 root)) gives
the side of arm1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..kinematics.posture import Posture

__all__ = ["arm1_side", "limb_features", "track_labels"]

_PAIRS = (("arm1", "arm2"), ("leg1", "leg2"))


def limb_features(P: Posture) -> np.ndarray:
    """(2 pairs, 2 limbs, 2 points, 3): root and tip of arm1, arm2, leg1, leg2, relative to the pelvis."""
    out = np.empty((2, 2, 2, 3))
    for i, pair in enumerate(_PAIRS):
        for j, lab in enumerate(pair):
            lp = P.limb(lab)
            out[i, j] = (lp.root - P.pelvis, lp.tip - P.pelvis)
    return out


def track_labels(
    postures: Sequence[Posture | None], *, window: int | None = None, tip_weight: float = 0.25
) -> list[tuple[bool, bool] | None]:
    """For each frame with a posture: whether to swap (arms, legs) so that labels follow the
    sequence; both pairs swap together (the module docstring), so the two flags are equal.
    ``window``: the frames with a posture each is compared with (None: ``SequenceConfig``'s
    ``track_window``).

    The first frame with a posture keeps its labels; frames without a posture give None. The
    roots (shoulders, hips) count fully and the tips by ``tip_weight``: roots cannot trade
    places without the body turning, while in a stride the feet pass each other within a
    frame at 5 Hz (equal weights swapped the legs every half stride there). The arms count only
    against frames where both are seen from the shoulder (``Posture.arms_seen``): elsewhere an
    arm's root is where its forearm leaves the torso.
    """
    if window is None:
        from .settings import SequenceConfig

        window = SequenceConfig().track_window
    history: list[np.ndarray] = []  # tracked features of the last frames with a posture
    seen: list[bool] = []  # ... and whether their arms' roots are the shoulders (``Posture.arms_seen``)
    torso: list[bool] = []  # ... and whether their legs' roots are hips (``Posture.torso_seen``)
    out: list[tuple[bool, bool] | None] = []
    for P in postures:
        if P is None:
            out.append(None)
            continue
        F = limb_features(P)
        swap = False
        if history:
            ref = np.stack(history[-window:])  # (W, 2, 2, 2, 3)
            w = np.array([1.0, tip_weight])  # per point: root, tip
            ok = np.array(seen[-window:]) & P.arms_seen  # arms' roots that are shoulders
            hips = np.array(torso[-window:]) & P.torso_seen  # legs' roots that are hips
            cost = np.zeros(2)  # keep, swap
            for i, r, root in ((0, ref[ok, 0], None), (1, ref[:, 1], hips)):
                wi = np.broadcast_to(w, (len(r), 2)).copy()
                if root is not None:
                    wi[~root, 0] = 0.0
                cost += [
                    (np.linalg.norm(r - F[i], axis=-1) * wi[:, None]).sum(),
                    (np.linalg.norm(r - F[i, ::-1], axis=-1) * wi[:, None]).sum(),
                ]
            swap = bool(cost[1] < cost[0])
        history.append(F[:, ::-1] if swap else F)  # both pairs' limbs exchanged
        seen.append(bool(P.arms_seen))
        torso.append(bool(P.torso_seen))
        out.append((swap, swap))
    return out


def arm1_side(postures: Sequence[Posture | None], results=None, *, min_votes: int = 3, margin: float = 0.3):
    """``"left"``, ``"right"`` or None: which side of the body arm1 (and leg1) is on.

    Votes, in the torso frame, for the direction the knees point to (legs bent by 10 degrees or
    more) and the feet point to (limbs whose end effector was cut; ``results`` give the cut
    nodes' positions); forward is -X of the torso frame exactly when arm1 is the left arm.
    None when there are fewer than ``min_votes`` votes or their mean is within ``margin`` of 0.
    """
    votes: list[float] = []
    for t, P in enumerate(postures):
        if P is None:
            continue
        x = P.global_rotations[0][:, 0]
        for lab in ("leg1", "leg2"):
            lp = P.limb(lab)
            rt = lp.tip - lp.root
            n = float(rt @ rt)
            if lp.bent and lp.bend_angle_deg >= 10.0 and n > 0:
                knee = lp.bend - (lp.root + float((lp.bend - lp.root) @ rt) / n * rt)
                if np.linalg.norm(knee) > 1e-9:
                    votes.append(float(knee @ x) / float(np.linalg.norm(knee)))
            if lp.effector_cut > 0 and results is not None and results[t] is not None:
                curve = results[t].skeleton
                toe = np.asarray(curve.euclidean[curve.limbs[lp.limb].nodes[-1]], dtype=np.float64) - lp.tip
                toe = toe - float(toe @ rt) / max(n, 1e-12) * rt  # across the shin only
                if np.linalg.norm(toe) > 1e-9:
                    votes.append(float(toe @ x) / float(np.linalg.norm(toe)))
    if len(votes) < min_votes:
        return None
    m = float(np.mean(votes))
    if abs(m) < margin:
        return None
    return "left" if m < 0 else "right"
