"""The steps of the sequence pass (``nssjax.sequence.run``'s module docstring, steps 2-6) on the
frames' ``nssjax.run`` results, one function each: ``correspond`` (2), ``model_and_poses`` (3 and
the gaps filled from neighbours), ``fit_filled_frames`` (4), ``low_pass`` (5), ``pose_frames`` (6);
and why a frame has no posture, the voxels a frame was posed from, the warnings about volumes of
no person's size."""

from __future__ import annotations

import time

import numpy as np

from ..config import Config
from ..errors import InvalidInputError, NssjaxError, TopologyNotFoundError
from ..kinematics.model import JOINT_NAMES, body_axes, globals_of, joint_positions, locals_of
from ..kinematics.posture import posture
from .correspondence import arm1_side, track_labels
from .fill import fill_gaps
from .filtering import lowpass, lowpass_rotations, min_frames
from .fit import UNEXPLAINED_LIMIT, fit_filled, fit_score
from .motion import Fill, FramePoses
from .normalize import normalized_model, outliers
from .pose import pose_model
from .prior import proportional_model, standing_pose
from .settings import SequenceConfig

__all__ = [
    "correspond", "fit_filled_frames", "low_pass", "model_and_poses", "pose_frames", "size_warnings", "voxel_points",
    "why_filled",
]  # fmt: skip


def why_filled(res) -> str | None:
    """Why a frame has no posture of its own (None: it has one)."""
    if res.posture is not None:
        return None
    if res.error is not None:
        return f"NSS failed: {res.error}"
    if res.posture_error and res.n_limbs == 5 and len(res.skeleton.branching) == 2:
        return f"no posture: {res.posture_error}"  # a human's topology, refused by posture (arms on the torso)
    return (
        f"{res.status.name}: {res.n_limbs} limb(s) at {len(res.skeleton.branching)} branching node(s), "
        "not five (limbs touching each other or the torso)"
    )


def correspond(results, cfg: Config, seq_cfg: SequenceConfig, centroids) -> tuple[list, list, str | None]:
    """Step 2: the frames' postures with outliers (and, with ``collapsed_torso=False``, collapsed
    torsos) set aside, their labels tracked between frames and the postures rebuilt with them
    (with ``"auto"``, a collapsed frame's labels those of the frames with a torso around it,
    ``_agreeing_orders``); the reason each frame has none; the side of arm1."""
    postures: list = [r.posture for r in results]
    reasons = [why_filled(r) for r in results]
    if seq_cfg.collapsed_torso is False or seq_cfg.collapsed_torso is np.False_:
        for k, P in enumerate(postures):
            if P is not None and not P.torso_seen:
                postures[k] = None
                reasons[k] = (
                    "its torso's curve collapsed into one branching node (arms hanging down against it): filled, "
                    "as SequenceConfig.collapsed_torso is off"
                )
    for k in outliers(postures, seq_cfg):
        postures[k] = None
        reasons[k] = "rejected: its torso, head or limb lengths disagree with the rest of the sequence"
    swaps = track_labels(postures, window=int(seq_cfg.track_window))
    orders: dict[int, tuple] = {}
    for k, (P, sw) in enumerate(zip(list(postures), swaps, strict=True)):
        if P is None or sw == (False, False):
            continue
        a1, a2, l1, l2 = (P.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
        orders[k] = ((a2, a1) if sw[0] else (a1, a2)) + ((l2, l1) if sw[1] else (l1, l2))
    for k, order in orders.items():
        postures[k] = posture(results[k].skeleton, results[k].embedding.points, cfg.posture, limb_order=order)
    if _auto(seq_cfg):  # on the tracked labels: a collapsed frame takes those of the frames with a torso
        for k, order in _agreeing_orders(postures, centroids).items():
            postures[k] = posture(results[k].skeleton, results[k].embedding.points, cfg.posture, limb_order=order)
    return postures, reasons, arm1_side(postures, results)


def _auto(seq_cfg: SequenceConfig) -> bool:
    c = seq_cfg.collapsed_torso
    return isinstance(c, str) and c == "auto"


def _tips(P, centroid) -> np.ndarray:
    """(4, 3): the tips of arm1, arm2, leg1, leg2 relative to the frame's voxel centroid."""
    return np.stack([P.limb(lab).tip - centroid for lab in ("arm1", "arm2", "leg1", "leg2")])


def _agreeing_orders(postures, centroids) -> dict[int, tuple]:
    """For each frame whose torso collapsed (``Posture.torso_seen`` False), where some frames
    have a torso of their own: the label order (arms and legs each kept or swapped) whose hands
    and feet lie nearest those frames' (relative to the voxel centroid; linear in time between
    the nearest such frames before and after, held beyond them). A collapsed frame's labels are
    told only by its hands and feet (its shoulders and hips are one node), so tracking them from
    its collapsed neighbours can swap left and right (131_01's frame 28); only frames whose
    order changes are returned."""
    seen = [t for t, P in enumerate(postures) if P is not None and P.torso_seen]
    if not seen:
        return {}
    ref = {t: _tips(postures[t], centroids[t]) for t in seen}
    out = {}
    for k, P in enumerate(postures):
        if P is None or P.torso_seen or not np.all(np.isfinite(centroids[k])):
            continue
        i = int(np.searchsorted(seen, k))
        a, b = seen[max(i - 1, 0)], seen[min(i, len(seen) - 1)]
        u = 0.0 if a == b else (k - a) / (b - a)
        R = (1.0 - u) * ref[a] + u * ref[b]
        F = _tips(P, centroids[k])
        d = np.linalg.norm(F - R, axis=1), np.linalg.norm(F[[1, 0, 3, 2]] - R, axis=1)
        swap_arms = bool(d[1][:2].sum() < d[0][:2].sum())
        swap_legs = bool(d[1][2:].sum() < d[0][2:].sum())
        if swap_arms or swap_legs:
            a1, a2, l1, l2 = (P.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
            out[k] = ((a2, a1) if swap_arms else (a1, a2)) + ((l2, l1) if swap_legs else (l1, l2))
    return out


def model_and_poses(postures, results, reasons, point_sets, centroids, voxel, seq_cfg, side, warnings):
    """Steps 3 and the first half of 4: the sequence's model, posed in each measured frame, the
    other frames filled from their neighbours (``fill_gaps``). ``(model, poses, measured joints,
    partial)``: ``partial`` marks measured frames whose arms are not seen, given to the fit as
    ``INTERPOLATED`` from their own pose. ``reasons`` and ``warnings`` are added to in place."""
    T = len(postures)
    fit_cfg = seq_cfg.fill_fit_config()
    measured = np.array([P is not None for P in postures])
    partial = np.zeros(T, dtype=bool)
    measured_joints = np.full((T, len(JOINT_NAMES), 3), np.nan)
    limbs_seen = max((r.n_limbs for r in results if r.skeleton is not None), default=0)
    if not measured.any() and fit_cfg is not None and limbs_seen >= 3:
        # no frame has five limbs, some show the head and legs (arms against the torso): a
        # proportional model, fitted into every frame (``prior``); a volume without three limbs
        # in any frame is not taken for a body (normalized_model raises)
        model = proportional_model(point_sets, voxel)
        first = next((k for k, p in enumerate(point_sets) if len(p) >= fit_cfg.sampling.min_points), None)
        if first is None:
            raise TopologyNotFoundError(
                f"no frame has a posture or {fit_cfg.sampling.min_points} voxels to fit a body model into; "
                "check the volumes"
            )
        r0, g0 = standing_pose(model, point_sets[first])
        poses = FramePoses(np.tile(r0, (T, 1)), np.tile(g0, (T, 1, 1, 1)), (Fill.HELD,) * T)
        warnings.append(
            "no frame has a posture (five limbs at a chest and a pelvis: the limbs touch the body throughout), so "
            "the model is a proportional one (Drillis and Contini) of the volumes' height, fitted into every frame"
        )
        reasons[:] = [
            (r or "no posture") + "; no frame of the sequence has one: a proportional model was fitted" for r in reasons
        ]
        return model, poses, measured_joints, partial
    model, model_warnings = normalized_model(postures, seq_cfg)
    warnings.extend(model_warnings)
    G = np.tile(np.eye(3), (T, len(model.bodies), 1, 1))
    root = np.zeros((T, 3))
    for k, P in enumerate(postures):
        if P is not None:
            root[k], G[k] = pose_model(model, P, seq_cfg.limb_pose)
            measured_joints[k] = joint_positions(P.segments)
    poses = fill_gaps(root, G, measured, anchors=centroids)
    collapsed = np.array([P is not None and not P.torso_seen for P in postures]) & _auto(seq_cfg)
    if fit_cfg is not None:  # arms against the torso: the model is fitted, from this pose, into the voxels
        partial[:] = [P is not None and not P.arms_seen for P in postures]
        partial |= collapsed
        fill = [Fill.INTERPOLATED if p else f for p, f in zip(partial, poses.fill, strict=True)]
        poses = FramePoses(poses.root, poses.rotations, tuple(fill))
        for k in np.flatnonzero(partial):
            reasons[k] = (
                f"arms against the torso (they leave it {postures[k].arm_drop_mm:.0f} mm below the neck): the "
                "model fitted from the frame's torso, head, legs and hands"
            ) if postures[k].torso_seen else (
                "its torso's curve collapsed into one branching node: the model fitted into its voxels from its "
                "own posture (head, arms, legs) or its neighbour's fit, whichever explains them best (its own "
                "pose where no fit is kept)"
            )  # fmt: skip
    elif collapsed.any() and (measured & ~collapsed).any():
        # no fits: a collapsed frame keeps its own pose where it explains the voxels at least as
        # well as the pose interpolated from the frames with a torso of their own
        other = fill_gaps(root, G, measured & ~collapsed, anchors=centroids)
        r2, g2, fill = np.array(poses.root), np.array(poses.rotations), list(poses.fill)
        for k in np.flatnonzero(collapsed):
            if len(point_sets[k]) == 0:
                continue
            own = fit_score(model, poses.root[k], poses.rotations[k], point_sets[k], voxel)
            theirs = fit_score(model, other.root[k], other.rotations[k], point_sets[k], voxel)
            if theirs < own:
                r2[k], g2[k], fill[k] = other.root[k], other.rotations[k], other.fill[k]
                reasons[k] = (
                    f"its torso's curve collapsed into one branching node and its own pose explains its voxels "
                    f"worse ({own:.0f} mm) than the one interpolated from its neighbours ({theirs:.0f} mm): "
                    "interpolated"
                )
        poses = FramePoses(r2, g2, tuple(fill))
    return model, poses, measured_joints, partial


def _fit_warnings(report) -> list[str]:
    out = []
    if report.stopped:
        out.append(f"{report.stopped} of {report.fitted} filled frames' model fits stopped before converging")
    if report.dropped:
        out.append(
            f"{report.dropped} filled frame(s) kept their interpolated pose: the model fitted into them left more "
            f"than {UNEXPLAINED_LIMIT:.0%} of their voxels, or of the model, unmatched (no body pose)"
        )
    return out


def low_pass(poses: FramePoses, model, fps: float, seq_cfg: SequenceConfig, timings: dict, warnings: list):
    """Step 5: joint angles (relative to the parent) and the root low-pass filtered.
    ``(local rotations, root, the cutoff used or None)``."""
    t = time.perf_counter()
    T = len(poses.fill)
    cutoff = seq_cfg.cutoff_for(fps)
    L = locals_of(poses.rotations, model.parents)
    root = poses.root
    used_cutoff: float | None = None
    if cutoff > 0:
        if T < min_frames(seq_cfg.order):
            warnings.append(
                f"{T} frames are too few to low-pass filter with a order-{seq_cfg.order} filter "
                f"(needs {min_frames(seq_cfg.order)}); the motion is not filtered"
            )
        elif cutoff >= fps / 2:
            raise InvalidInputError(f"cutoff_hz {cutoff:g} must be below the Nyquist frequency fps/2 = {fps / 2:g} Hz")
        else:
            try:
                L = lowpass_rotations(L, fps, cutoff=cutoff, order=seq_cfg.order)
                root = lowpass(root, fps, cutoff=cutoff, order=seq_cfg.order)
                used_cutoff = cutoff
            except NssjaxError as exc:
                warnings.append(f"the motion is not filtered: {exc}")
    timings["filter"] = time.perf_counter() - t
    return L, root, used_cutoff


BODY_EXTENT_MM = (300.0, 5000.0)
"""The largest extent of a person's volume lies in this range (mm): outside it the voxel size is
likely in another unit (metres given as mm: a 1.8 mm person) or the volume is no person's."""


def size_warnings(vols) -> list[str]:
    """Warnings for volumes whose size is not a person's, or whose voxel sizes differ."""
    out = []
    sizes = {tuple(np.round(np.asarray(v.voxel_size, dtype=float), 6)) for v in vols}
    if len(sizes) > 1:
        out.append(f"the frames have {len(sizes)} voxel sizes ({sorted(sizes)}); one sequence should have one")
    ext = []
    for v in vols[:: max(1, len(vols) // 10)]:
        idx = v.indices()
        if len(idx):
            ext.append(float(np.max((idx.max(0) - idx.min(0) + 1) * np.asarray(v.voxel_size))))
    if ext and not BODY_EXTENT_MM[0] <= float(np.median(ext)) <= BODY_EXTENT_MM[1]:
        out.append(
            f"the volumes are {np.median(ext):.4g} mm across at {vols[0].voxel_mm:g} mm voxels, not a "
            f"person's {BODY_EXTENT_MM[0]:g}-{BODY_EXTENT_MM[1]:g} mm: is the voxel size in mm? (the pipeline's "
            "lengths are in mm)"
        )
    return out


def _refused_starts(model, results, postures, poses: FramePoses, limb_pose, posture_cfg) -> dict:
    """One more fit start for each filled frame whose posture the proportion rule refused: the
    model posed from it, with the arm and leg labels (four orders) whose joints lie nearest the
    frame's interpolated or held pose (the sequence's labels)."""
    out = {}
    for k, res in enumerate(results):
        P0 = getattr(res, "refused_posture", None)
        if P0 is None or postures[k] is not None or poses.fill[k] is Fill.MEASURED:
            continue
        ref = joint_positions(body_axes(model, poses.root[k], poses.rotations[k]))
        a1, a2, l1, l2 = (P0.limb(lab).limb for lab in ("arm1", "arm2", "leg1", "leg2"))
        best = None
        for order in ((a1, a2, l1, l2), (a2, a1, l1, l2), (a1, a2, l2, l1), (a2, a1, l2, l1)):
            try:
                P = posture(res.skeleton, res.embedding.points, posture_cfg, limb_order=order)
                r, g = pose_model(model, P, limb_pose)
            except NssjaxError:
                continue
            d = float(np.nansum(np.linalg.norm(joint_positions(body_axes(model, r, g)) - ref, axis=-1)))
            if best is None or d < best[0]:
                best = (d, r, g)
        if best is not None:
            out[k] = (best[1], best[2])
    return out


def voxel_points(res) -> np.ndarray:
    """The voxel centres (mm) NSS used (the largest component), else the volume's."""
    p = res.volume.points()
    if res.embedding is not None:
        p = p[np.asarray(res.embedding.point_indices)]
    return p


def fit_filled_frames(
    model, poses: FramePoses, results, postures, partial, point_sets, centroids, voxel, cfg: Config,
    seq_cfg: SequenceConfig, timings: dict, warnings: list,
) -> FramePoses:
    """Step 4: the model fitted into the voxels of the frames without a posture of their own, and
    of those whose arms are not seen (``partial``), from the starts ``fit.fit_filled`` tries plus
    the refused postures (``_refused_starts``); a partial frame whose fit is not kept stays
    ``Fill.MEASURED`` (its own pose). ``timings["fit_filled"]`` where a frame was fitted."""
    fit_cfg = seq_cfg.fill_fit_config()
    if fit_cfg is None:
        return poses
    t = time.perf_counter()
    extra = _refused_starts(model, results, postures, poses, seq_cfg.limb_pose, cfg.posture)
    poses, report = fit_filled(model, poses, point_sets, centroids, fit_cfg, voxel, extra=extra)
    fill = [Fill.MEASURED if p and f is Fill.INTERPOLATED else f for p, f in zip(partial, poses.fill, strict=True)]
    if report.fitted:
        timings["fit_filled"] = time.perf_counter() - t
    warnings.extend(_fit_warnings(report))
    return FramePoses(poses.root, poses.rotations, tuple(fill))


def pose_frames(model, L, root, timings: dict) -> tuple[np.ndarray, np.ndarray]:
    """Step 6: every frame's global body frames and body axes (forward kinematics of the model,
    all frames in one call): ``(G (T, B, 3, 3), segments (T, B, 2, 3))``."""
    t = time.perf_counter()
    G = globals_of(L, model.parents)
    segments = body_axes(model, root, G)
    timings["forward_kinematics"] = time.perf_counter() - t
    return G, segments
