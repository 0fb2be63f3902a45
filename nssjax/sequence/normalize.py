"""One normalized kinematic model for a sequence (Chu et al., step 7: averaged lengths and radii).

Lengths are medians over the frames with a posture: the torso (pelvis to chest), the head (chest to head
centre), and each limb's whole length from its root. The limb roots (shoulders, hips) are not where the
skeleton curve's limbs begin: the branching node swallows the top of each limb, so the first limb node lies
well down the arm. Every frame's upper segment still points at the joint it turns about, so each root is the
*functional joint centre*, the point nearest to all frames' upper-segment lines in the torso frame
(``_pivot``); where the lines hardly differ (a limb that barely moves), a prior decides: for a shoulder,
where the arm's line meets the torso cylinder or the chest's level (``_shoulder_guess``). Where a limb is
split is only known in frames where it is bent, so the upper fraction of a limb is the median over frames
bent by at least ``min_bend_deg``; a limb bent that much in too few frames (``min_bent_frames``: a kink of a
straight limb's curve in one or two frames is not a joint) gets the human proportion
(``DEFAULT_UPPER_FRACTION``) and a warning. With ``symmetric=True`` both arms (and legs) share their
lengths, radii and mirrored offsets.

A frame whose arms leave the torso far below the neck (``Posture.arms_seen`` False: the upper arms against
the torso) gives its torso, head and legs but not its arms: arm lengths, roots and radii come from the
frames that see the arms; when none does, the arms' lengths and shoulders are a human's proportions of the
measured torso, head and legs (``prior.PROPORTIONS``), with a warning. A frame whose torso curve collapsed
into one branching node (``Posture.torso_seen`` False: chest and pelvis are that node's ends, the hips less
sure) gives its head but not the torso's length, the hips or the legs' lengths, unless no frame has a torso
of its own.

Frames whose torso, head or limb lengths are off the sequence's median by more than ``outlier_tolerance``
(relative) are outliers (a limb mistaken for another, a leg cut at the crotch): ``outliers`` names them so
that the sequence pass fills them like fused frames. A collapsed torso's length is left out of that
comparison (unless every frame's collapsed). Measured: experiments/results/design_notes.md, section
"sequence.normalize".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InvalidInputError, TopologyNotFoundError
from ..kinematics.body import BODIES, HEAD, LOWER, TORSO, UPPER, lower, upper
from ..kinematics.model import KinematicModel
from ..kinematics.posture import Posture, frame_lengths
from .prior import PROPORTIONS
from .settings import MIN_BEND_DEG, OUTLIER_TOLERANCE, REACH_TOLERANCE, SequenceConfig

__all__ = [
    "DEFAULT_UPPER_FRACTION",
    "MIN_BEND_DEG",
    "OUTLIER_TOLERANCE",
    "REACH_TOLERANCE",
    "frame_lengths",
    "normalized_model",
    "outliers",
]

DEFAULT_UPPER_FRACTION = {"arm": 0.42, "leg": 0.5}
"""Upper arm / shoulder-to-hand-end and thigh / hip-to-ankle of Drillis and Contini's segment table
(upper arm 0.186, forearm 0.146, hand 0.108, thigh 0.245, shin 0.246 of stature): an arm's curve
runs to the end of the hand, a leg's to the ankle (the foot is cut off as an end effector)."""

_LIMBS = ("arm1", "arm2", "leg1", "leg2")





def outliers(postures: Sequence[Posture | None], config: SequenceConfig | None = None) -> list[int]:
    """Frames whose body lengths are off the sequence's medians by more than ``config``'s
    ``outlier_tolerance`` (the torso and the legs; ``OUTLIER_TOLERANCE``) or ``reach_tolerance``
    (the head and the arms: ``REACH_TOLERANCE``); None: ``SequenceConfig()``."""
    cfg = SequenceConfig() if config is None else config
    if not isinstance(cfg, SequenceConfig):
        raise InvalidInputError(f"config must be a SequenceConfig, got {type(cfg).__name__}")
    tolerance, reach_tolerance = cfg.outlier_tolerance, cfg.reach_tolerance
    idx = [t for t, P in enumerate(postures) if P is not None]
    if len(idx) < 3:
        return []
    L = np.stack([frame_lengths(postures[t]) for t in idx])
    collapsed = np.array([not postures[t].torso_seen for t in idx])
    if not collapsed.all():  # a collapsed torso's length is no measurement (the model leaves it out too)
        L[collapsed, 0] = np.nan
    seen = np.isfinite(L)
    med = np.array([np.median(L[seen[:, j], j]) if seen[:, j].any() else np.nan for j in range(L.shape[1])])
    with np.errstate(invalid="ignore"):
        tol = np.array([tolerance, reach_tolerance, reach_tolerance, reach_tolerance, tolerance, tolerance])
        bad = np.any(np.abs(L - med) > tol * med, axis=1)  # NaN (arms not seen) never counts
    return [t for t, b in zip(idx, bad, strict=True) if b]


def _pooled(values: dict[str, list[float]], keys: Sequence[str], symmetric: bool) -> dict[str, float]:
    if symmetric:
        both = [v for k in keys for v in values[k]]
        m = float(np.median(both)) if both else float("nan")
        return dict.fromkeys(keys, m)
    return {k: float(np.median(values[k])) if values[k] else float("nan") for k in keys}


def _upper_lines(good: Sequence[Posture], label: str) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) points and unit directions of a limb's upper segment (root to bend; root to tip
    when straight) in the torso frame of each frame, relative to the pelvis."""
    p, d = [], []
    for P in good:
        lp = P.limb(label)
        R0 = P.global_rotations[0]
        v = (lp.bend if lp.bent else lp.tip) - lp.root
        n = float(np.linalg.norm(v))
        p.append(R0.T @ (lp.root - P.pelvis))
        d.append(R0.T @ v / n if n > 1e-9 else np.zeros(3))
    return np.asarray(p), np.asarray(d)


def _pivot(p: np.ndarray, d: np.ndarray, q: np.ndarray, *, prior: float = 0.05, scale_mm: float = 30.0):
    """The point nearest (least squares, Huber-weighted at ``scale_mm``) to the lines ``p_t + s d_t``:
    the centre a limb's upper segment turns about over the sequence, its *functional joint
    centre* (the pivot point of motion-capture calibration). ``q`` (a point per line) is a weak
    prior (``prior`` per line, median of ``q``) that fixes the directions the lines do not: a
    limb that hardly moves gives nearly parallel lines."""
    x0 = np.median(q, axis=0)
    if len(p) < 2:
        return x0
    x = x0
    w = np.ones(len(p))
    for _ in range(8):
        M = np.eye(3)[None] - d[:, :, None] * d[:, None, :]  # projectors off each line
        A = np.einsum("f,fij->ij", w, M) + prior * np.sum(w) * np.eye(3)
        b = np.einsum("f,fij,fj->i", w, M, p) + prior * np.sum(w) * x0
        x = np.linalg.solve(A, b)
        r = np.linalg.norm(np.einsum("fij,fj->fi", M, x[None] - p), axis=1)
        w = np.minimum(1.0, scale_mm / np.maximum(r, 1e-9))
    return x


def _shoulder_guess(p: np.ndarray, d: np.ndarray, radius: np.ndarray, chest_z: float) -> np.ndarray:
    """Per frame, where the upper arm's line, followed back from the measured root, meets the
    torso: its cylinder (``radius`` about the torso axis, the frame's Z) or the chest's level,
    whichever comes first (a hanging arm beside the torso reaches the chest level; a raised or
    horizontal one enters the cylinder). The chest node sits at the shoulders' height."""
    out = p.copy()
    u = np.linspace(0.0, 400.0, 81)  # mm back along the line, 5 mm steps
    for t in range(len(p)):
        X = p[t][None] - u[:, None] * d[t][None]
        inside = (np.hypot(X[:, 0], X[:, 1]) <= radius[t]) | (X[:, 2] >= chest_z)
        if inside[0]:
            continue
        k = np.flatnonzero(inside)
        if len(k):
            out[t] = X[k[0]]
    return out


def _proportional_arms(lengths: np.ndarray, offsets: np.ndarray) -> None:
    """The arms' lengths and roots (in place) from a human's proportions (``prior.PROPORTIONS``) of
    the stature that the measured torso, head and legs give: shoulders at the chest's level, half
    the biacromial width out, arm1's on the torso's -Y side."""
    p = PROPORTIONS
    measured = lengths[TORSO] + lengths[HEAD] + 0.5 * sum(lengths[upper(i)] + lengths[lower(i)] for i in (2, 3))
    H = float(measured / (p["torso"] + p["head"] + p["thigh"] + p["shin"]))
    for i, side in ((0, -1.0), (1, 1.0)):
        lengths[upper(i)], lengths[lower(i)] = p["upper_arm"] * H, p["lower_arm"] * H
        offsets[upper(i)] = (0.0, side * p["shoulder_half_width"] * H, lengths[TORSO])


def normalized_model(
    postures: Sequence[Posture | None],
    config: SequenceConfig | None = None,
    *,
    functional_roots: bool = True,
    min_segment_fraction: float = 0.3,
) -> tuple[KinematicModel, tuple[str, ...]]:
    """The sequence's model from its label-consistent postures, and warnings; ``config``'s
    ``symmetric``, ``min_bend_deg``, ``min_bent_frames`` and ``min_bent_share`` (the module
    docstring; None: ``SequenceConfig()``).

    ``functional_roots``: each limb root (shoulder, hip) is the point nearest to the limb's
    upper-segment lines over the sequence, in the torso frame (``_pivot``), with a weak prior
    on where each frame's upper-arm line meets the torso (``_shoulder_guess``) or, for the
    hips, on the measured roots; else the median of those priors.

    ``min_segment_fraction``: a frame's bend tells where its limb splits only when both
    segments, from the functional root, are at least this fraction of the limb (the human upper
    segment is 0.42 of an arm to the hand's end and 0.5 of a leg, ``DEFAULT_UPPER_FRACTION``):
    a nearly straight limb's largest angle is often a kink of the curve a few voxels from its
    root (jumping jacks at 20 mm: 16-17 deg at 90-96 mm of a 640 mm arm curve, 0.28 of the arm
    from its functional root), and those frames alone put the elbow there (upper arm 205 mm,
    true 326). Measured from the curve's own root instead, the test also dropped real elbows
    where the curve starts far down the arm (MakeHuman 10_01: elbows 50-150 mm past the
    curve's root, 0.14-0.31 of it).
    """
    cfg = SequenceConfig() if config is None else config
    if not isinstance(cfg, SequenceConfig):
        raise InvalidInputError(f"config must be a SequenceConfig, got {type(cfg).__name__}")
    symmetric, min_bend_deg = cfg.symmetric, cfg.min_bend_deg
    min_bent_frames, min_bent_share = cfg.min_bent_frames, cfg.min_bent_share
    good = [P for P in postures if P is not None]
    if not good:
        raise TopologyNotFoundError(
            "no frame of the sequence has a posture (five limbs at a chest and a pelvis), so there is no "
            "model to build; check the volumes (nssjax.run on one frame shows what NSS finds)"
        )
    warnings: list[str] = []
    torso_rows, arm_rows, measured, no_arms = _model_frames(good, warnings)
    L = np.stack([frame_lengths(P, measured=measured) for P in good])
    B = len(BODIES)
    lengths = np.zeros(B)
    lengths[TORSO] = float(np.median(L[torso_rows, 0]))
    lengths[HEAD] = float(np.median(L[:, 1]))
    offsets = _limb_roots(good, torso_rows, arm_rows, lengths[TORSO], symmetric, functional_roots)
    offsets[HEAD] = (0.0, 0.0, lengths[TORSO])
    total, frac = _limb_samples(good, torso_rows, arm_rows, offsets, min_bend_deg, min_segment_fraction)
    _split_limbs(
        lengths, total, frac, torso_rows, arm_rows, symmetric, min_bend_deg, min_bent_frames, min_bent_share, warnings
    )
    radii = _model_radii(good, arm_rows, lengths, symmetric, warnings)
    if no_arms:  # the parts seen (forearms, hands) would make short arms rooted down the arm
        _proportional_arms(lengths, offsets)
    for u, lo in zip(UPPER, LOWER, strict=True):
        offsets[lo] = (0.0, 0.0, lengths[u])
    return KinematicModel(lengths=lengths, radii=radii, offsets=offsets), tuple(warnings)


def _model_frames(good: Sequence[Posture], warnings: list[str]) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """Which frames make the model's torso and legs, and which its arms; whether any torso was
    measured and whether no frame sees the arms (then appends a warning)."""
    # the frames whose torso (its length, its frame, the hips on it) makes the model's: not those
    # whose torso curve collapsed into one node (``Posture.torso_seen``) or whose thighs merge in
    # the hull (``Posture.hips_seen``: the pelvis placed by a proportion), unless no other has one
    torso_rows = np.array([P.torso_seen and P.hips_seen for P in good])
    measured = bool(torso_rows.any())
    if not measured:
        torso_rows[:] = True
    arm_rows = np.array([P.arms_seen for P in good]) & torso_rows  # the frames whose arms make the model's
    no_arms = not arm_rows.any()
    if no_arms:
        arm_rows[:] = torso_rows
        warnings.append(
            "no frame of the sequence sees the arms from the shoulders (they leave the torso far below the neck "
            "in every frame): the arms' lengths and shoulders are a human's proportions (Drillis and Contini) of "
            "the measured torso, head and legs"
        )
    return torso_rows, arm_rows, measured, no_arms


def _limb_roots(
    good: Sequence[Posture],
    torso_rows: np.ndarray,
    arm_rows: np.ndarray,
    torso_length: float,
    symmetric: bool,
    functional_roots: bool,
) -> np.ndarray:
    """(B, 3) offsets holding the limb roots on the torso (torso frame, relative to the pelvis),
    the other rows zero. The measured root (the first curve node past the branching node) lies
    down the limb, so the root is the functional joint centre, the point nearest to all frames'
    upper-segment lines (``functional_roots``)."""
    mirror = np.array([1.0, -1.0, 1.0])  # arm1's root is on the torso's -Y side (X = Z x (arm1 - arm2))
    offsets = np.zeros((len(BODIES), 3))
    r_torso = np.array([P.radii[TORSO] for P in good])
    r_torso = np.where(np.isfinite(r_torso), r_torso, np.nanmedian(r_torso) if np.any(np.isfinite(r_torso)) else 0.0)

    def fit(p, d, q):
        return _pivot(p, d, q) if functional_roots else np.median(q, axis=0)

    arms_good = [P for P, seen in zip(good, arm_rows, strict=True) if seen]
    legs_good = [P for P, seen in zip(good, torso_rows, strict=True) if seen]
    for a, b in (("arm1", "arm2"), ("leg1", "leg2")):
        frames = arms_good if a == "arm1" else legs_good
        (pa, da), (pb, db) = _upper_lines(frames, a), _upper_lines(frames, b)
        if a == "arm1":  # the measured shoulders lie down the arm: the prior is where it meets the torso
            qa, qb = (_shoulder_guess(p_, d_, r_torso[arm_rows], torso_length) for p_, d_ in ((pa, da), (pb, db)))
        else:  # the hips are already placed at the pelvis level (``posture``)
            qa, qb = pa, pb
        if symmetric:  # both sides pooled, arm1's (leg1's) mirrored onto arm2's side
            m = fit(*(np.concatenate([x * mirror, y]) for x, y in ((pa, pb), (da, db), (qa, qb))))
            ra, rb = m * mirror, m
        else:
            ra, rb = fit(pa, da, qa), fit(pb, db, qb)
        offsets[BODIES.index(f"{a}_upper")] = ra
        offsets[BODIES.index(f"{b}_upper")] = rb
    return offsets


def _limb_samples(
    good: Sequence[Posture],
    torso_rows: np.ndarray,
    arm_rows: np.ndarray,
    offsets: np.ndarray,
    min_bend_deg: float,
    min_segment_fraction: float,
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Per limb, each frame's whole length from the model's root (root to tip), and the upper
    fraction of the frames bent by at least ``min_bend_deg`` away from the limb's ends."""
    total: dict[str, list[float]] = {lab: [] for lab in _LIMBS}
    frac: dict[str, list[float]] = {lab: [] for lab in _LIMBS}
    for P, seen, torso in zip(good, arm_rows, torso_rows, strict=True):
        for i, lab in enumerate(_LIMBS):
            if not (seen if lab.startswith("arm") else torso):
                continue
            lp = P.limb(lab)
            r = P.pelvis + P.global_rotations[TORSO] @ offsets[upper(i)]
            up, lo = np.linalg.norm(lp.bend - r), np.linalg.norm(lp.tip - lp.bend)
            total[lab].append(float(up + lo) if lp.bent else float(np.linalg.norm(lp.tip - r)))
            if lp.bent and lp.bend_angle_deg >= min_bend_deg and up + lo > 0:
                f = float(up / (up + lo))
                if min_segment_fraction <= f <= 1.0 - min_segment_fraction:
                    frac[lab].append(f)
    return total, frac


def _split_limbs(
    lengths: np.ndarray,
    total: dict[str, list[float]],
    frac: dict[str, list[float]],
    torso_rows: np.ndarray,
    arm_rows: np.ndarray,
    symmetric: bool,
    min_bend_deg: float,
    min_bent_frames: int,
    min_bent_share: float,
    warnings: list[str],
) -> None:
    """The limbs' upper and lower lengths (in ``lengths``): median whole lengths split at the median
    upper fraction; a limb bent in too few frames (``min_bent_frames``, ``min_bent_share``) is split
    by the human proportion (``DEFAULT_UPPER_FRACTION``), with a warning (its ``frac`` list is cleared)."""
    pairs = (("arm1", "arm2"), ("leg1", "leg2"))
    need_by = {
        a: min(max(int(min_bent_frames), int(np.ceil(min_bent_share * n))), n)
        for a, n in (("arm1", int(arm_rows.sum())), ("leg1", int(torso_rows.sum())))
    }
    for a, b in pairs:
        need = need_by[a]
        for group in ((a, b),) if symmetric else ((a,), (b,)):
            if sum(len(frac[k]) for k in group) < need:
                for k in group:
                    frac[k] = []
    totals = {k: v for pr in pairs for k, v in _pooled(total, pr, symmetric).items()}
    fracs = {k: v for pr in pairs for k, v in _pooled(frac, pr, symmetric).items()}
    for i, lab in enumerate(_LIMBS):
        need = need_by["arm1" if lab.startswith("arm") else "leg1"]
        if not np.isfinite(fracs[lab]):
            fracs[lab] = DEFAULT_UPPER_FRACTION[lab[:3]]
            warnings.append(
                f"{lab} is bent by {min_bend_deg:g} degrees or more (away from its ends) in fewer than {need} "
                f"frame(s) of this sequence{' (both sides counted together)' if symmetric else ''}, so where it "
                f"bends is unknown: split at the human proportion {fracs[lab]:g}"
            )
        lengths[upper(i)] = fracs[lab] * totals[lab]
        lengths[lower(i)] = (1.0 - fracs[lab]) * totals[lab]


def _model_radii(
    good: Sequence[Posture], arm_rows: np.ndarray, lengths: np.ndarray, symmetric: bool, warnings: list[str]
) -> np.ndarray:
    """Medians of the frames' fitted radii (NaN where a body had no voxels; the upper arms only from
    frames that see them), both sides pooled when ``symmetric``; a body never measured gets 0.15
    of its length, with a warning."""
    B = len(BODIES)
    R = np.stack([P.radii for P in good])
    # arms not seen from the shoulder: their radii are the forearms' only
    R[~arm_rows, upper(0) : lower(1) + 1] = np.nan
    radii = np.array([np.nanmedian(R[:, b]) if np.any(np.isfinite(R[:, b])) else np.nan for b in range(B)])
    if symmetric:
        for a, b in ((UPPER[0], UPPER[1]), (LOWER[0], LOWER[1]), (UPPER[2], UPPER[3]), (LOWER[2], LOWER[3])):
            col = np.concatenate([R[:, a], R[:, b]])
            if np.any(np.isfinite(col)):
                radii[a] = radii[b] = float(np.nanmedian(col))
    missing = ~np.isfinite(radii)
    if np.any(missing):
        radii[missing] = 0.15 * lengths[missing]
        warnings.append(f"no voxels to measure the radius of {[BODIES[b] for b in np.flatnonzero(missing)]}")
    return radii
