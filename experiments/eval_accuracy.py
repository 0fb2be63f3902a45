"""Accuracy of the whole pipeline (issue 7): synthetic bodies performing BVH clips and
procedural motions, voxelized directly or carved from a virtual rig, through
``nssjax.run_sequence``, scored against the bodies' own joints (``nssjax.evaluation``).

    python experiments/eval_accuracy.py --bvh FILE [FILE ...] --voxel-mm 25 \\
        --body capsules|makehuman --cameras 0|N --fps 10 --max-frames 60 --json OUT.json

Per clip: each clip is resampled to ``--fps`` (then every ``--every``-th frame is kept, so the
sequence runs at fps / every), posed on the body and voxelized directly (``--cameras 0``) or
rendered by an N-camera three-sided rig (``synth.three_sided_rig`` around the clip's floor
area, at least the paper's 4 x 4 x 2.5 m) and carved (``capture.Carver``, every camera that
sees a voxel must see it in its silhouette). A capsule body's silhouette marks the pixels
whose centre ray hits it (``--silhouette-coverage center``, as the MakeHuman mesh is filled,
and as a segmentation that thresholds at half a pixel's coverage), or every pixel its footprint
touches (``any``: a segmentation that keeps all mixed pixels, grows each view by half a pixel's
diagonal; 65% more voxels than direct at 25 mm with 8 cameras, against 11% for ``center``, on
fair1_zombie frame 3; ``compare_silhouette_coverage.py``). ``--artifacts`` perturbs the volumes with
``synth.ArtifactModel()`` (after carving, for carved volumes).

Measures (per frame and joint in the JSON's ``frames``; per clip and frame-weighted over all
clips in ``summary``):

- ``separable_fraction``: frames where no limb touches the rest of the body away from its
  joint (ground truth of the directly voxelized frame, also for carved frames);
- ``topology_success``: frames where NSS found the five limbs at a chest and a pelvis (a
  posture of the frame's own); ``topology_success_separable``: the same over separable frames;
- ``posture_coverage``: frames with a pose in the motion, measured or filled;
- ``mpjpe_mm``: mean position error of the target joints (head, elbows, wrists, knees,
  ankles: ``nssjax.evaluation.TARGET_JOINTS``) over frames with a pose; ``mpjpe_all_mm`` the
  same over all 17 joints of the model. Recovered joints are matched to ground-truth joints by
  the model's labels, one side assignment per sequence (``score_motion``);
- ``bone_dir_err_deg_median``: median angle between recovered and true bone directions;
- ``bone_length_cv``: mean over bones of the coefficient of variation of the recovered bone
  length over the sequence (0 for one rigid model);
- ``jitter_ratio``: mean |acceleration| of the target joints, recovered / ground truth;
- ``sec_per_frame``: median seconds of ``nssjax.run`` per frame after a warm-up run of the
  first frame (``compile_s``: the warm-up's extra seconds, the first compilation).

``--random-bodies N`` adds N sequences on bodies of randomized proportions
(``synth.random_proportions(--body-seed + i)``: each segment length +-25%, radii +-30%,
statures 1.1-2.0 m), body i performing the i-th of the requested clips (cycled), named
``<clip>~body<seed>``; a body whose proportions are not a human's is skipped with the reason.

``--cv`` (leave-one-clip-out): each clip's frames go through ``nssjax.run`` once, then the
sequence pass (``nssjax.sequence.run.sequence_pass``) runs with every value of every choice in
``CV_GRIDS[--cv-grid]`` (one choice varied at a time, the others at their defaults); per choice
and held-out clip, the value with the lowest frame-weighted MPJPE on the other clips is picked
(the default on a tie) and scored on the held-out clip (a value that gives no motion on a clip counts
``NO_MOTION_MM``). The JSON's ``cv`` and the Markdown's cross-validation table give, per choice,
the in-sample MPJPE of the default, the value best on all clips, the held-out MPJPE and the
values picked. ``--cv-grid posture`` varies the posture stage's thresholds (``PostureConfig``):
every frame's curve reposed with the value (``nssjax.pipeline.repose``; NSS not redone), then the
sequence pass with it.

``--subjects 2`` (several subjects, issue 26): besides each clip alone, consecutive clips are paired
(A, B; an odd last clip with the first) into two-body scenes (``synth.synthesize_scene``, the same
body): B ``--subjects-apart-mm`` beside A's mean pelvis (*apart*) and ``--subjects-near-mm`` beside
it (*side by side*: arms touch), each through ``nssjax.run_sequence(..., subjects=2)`` (carved:
``--cameras N`` with capsule bodies, the rig given as ``cameras``). Each body is scored against the
tracked subject holding most of its voxels, over that subject's frames, beside its clip alone.

A clip whose joint names cannot be mapped (or that fails otherwise before NSS) is listed in
``skipped`` with the reason. ``--collect A.json B.json ... --md OUT.md`` writes one table of
the summaries of earlier runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import nssjax
import nssjax.synth as S
from nssjax.capture import Carver, VoxelGrid
from nssjax.errors import NssjaxError
from nssjax.evaluation import BONES, TARGET_JOINTS, score_motion
from nssjax.io.atomic import atomic_open
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.kinematics.settings import PostureConfig
from nssjax.pipeline import repose
from nssjax.sequence import SequenceConfig
from nssjax.sequence.motion import Fill
from nssjax.sequence.run import sequence_pass
from nssjax.synth.bvh_body import body_problem, bvh_motion

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data"
PAPER_BOX_MM = (4000.0, 4000.0, 2500.0)
_TARGET_COLS = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
TARGETS = {
    "direct": {
        "topology_success_separable": 1.0, "posture_coverage": 1.0, "mpjpe_mm": 40.0, "bone_dir_err_deg_median": 5.0,
    },
    "carved": {"topology_success_separable": 0.95, "mpjpe_mm": 60.0},
}  # fmt: skip
"""The issue's targets at 25 mm: direct voxelization, and 8-camera carving."""

CV_GRIDS = {
    "tiny": {"collapsed_torso": ("auto", False)},
    "posture_tiny": {"posture.min_arm_to_head": (1.0, 50.0)},
    "torso": {"collapsed_torso": ("auto", True, False)},
    "outlier": {"outlier_tolerance": (0.05, 0.1, 0.15, 0.25, 0.35)},
    "reach": {"reach_tolerance": (0.35, 0.6, 0.9), "outlier_tolerance": (0.15, 0.25, 0.35, 0.5)},
    "default": {
        "collapsed_torso": ("auto", True, False),
        "outlier_tolerance": (0.15, 0.25, 0.35, 0.5),
        "reach_tolerance": (0.35, 0.6, 0.9),
        "min_bend_deg": (10.0, 15.0, 20.0, 25.0, 30.0),
    },
    "posture": {
        "posture.min_arm_to_head": (0.6, 0.8, 1.0, 1.25),
        "posture.max_arm_drop": (0.15, 0.25, 0.4),
    },
}
"""The choices made from data that ``--cv`` cross-validates, and their values: the sequence pass's
(``SequenceConfig`` fields) and the posture stage's (``posture.`` + a ``PostureConfig`` field: every
frame reposed from its curve, ``pipeline.repose``, and the sequence pass run with that setting)."""


def _default(choice: str):
    """A choice's default value: a ``SequenceConfig`` field, or ``posture.`` + a ``PostureConfig`` field."""
    if choice.startswith("posture."):
        return getattr(PostureConfig(), choice.removeprefix("posture."))
    return getattr(SequenceConfig(), choice)

NO_MOTION_MM = 1000.0
"""What a clip scores in ``--cv`` under a setting that gives it no motion at all."""


# ---------------------------------------------------------------------------------------------
# the body performing a motion, and its volumes


def _leg_length(J: np.ndarray) -> float:
    ix = S.JOINTS.index
    hip, knee, ankle = (J[[ix(f"l_{n}"), ix(f"r_{n}")]] for n in ("hip", "knee", "ankle"))
    return float(np.mean(np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)))


def synthesize(motion, body: str, voxel: float, artifacts, mh_body=None):
    """Direct frames (ground truth) and the silhouette source of each frame: Capsules, or a
    posed MakeHuman mesh ``(vertices, triangles)``."""
    if body == "capsules":
        seq = S.synthesize(motion, voxel, artifacts=artifacts)
        return seq, [f.capsules for f in seq.frames]
    from nssjax.synth.makehuman import makehuman_motion_frames, pose_makehuman

    # the same root scale and lift as makehuman_motion_frames, to render the same skin
    rs = _leg_length(mh_body.joints) / float(np.mean([_leg_length(J) for J in motion.joints]))
    seq = makehuman_motion_frames(mh_body, motion, voxel, root_scale=rs, artifacts=artifacts)
    poses = [pose_makehuman(mh_body, J, root_scale=rs) for J in motion.joints]
    lift = np.array([0.0, 0.0, -min(float(p.vertices[:, 2].min()) for p in poses)])
    return seq, [(p.vertices + lift, mh_body.triangles) for p in poses]


def rig_for(seq, n_cameras: int):
    """A three-sided rig around the motion's floor area (at least the paper's box)."""
    lo = np.min([f.volume.origin for f in seq.frames], axis=0)
    hi = np.max([f.volume.origin + (np.array(f.volume.shape) - 1) * f.volume.voxel_size for f in seq.frames], axis=0)
    centre = (lo + hi) / 2
    size = np.maximum(np.array(PAPER_BOX_MM), np.r_[hi[:2] - lo[:2] + 1000.0, hi[2] + 500.0])
    box_lo = np.r_[centre[:2] - size[:2] / 2, 0.0]
    return S.three_sided_rig(n_cameras, bounds=(box_lo, box_lo + size))


def carved_volumes(seq, sources, n_cameras: int, voxel: float, artifacts, seed: int = 1, coverage: str = "center"):
    """Silhouettes of each frame from the rig, carved on the direct frames' grid grown by 300 mm
    (down to the floor, z = 0)."""
    rig = rig_for(seq, n_cameras)
    v0 = seq.frames[0].volume
    vs = np.asarray(v0.voxel_size, dtype=np.float64)
    k = np.ceil(300.0 / vs).astype(int)
    k_floor = np.r_[k[:2], int(np.floor(v0.origin[2] / vs[2]))]  # down to the floor, z = 0
    shape = np.array(v0.shape) + k + k_floor
    grid = VoxelGrid(tuple(shape.tolist()), vs, v0.origin - k_floor * vs)  # aligned with the direct grid
    sils = [S.render_silhouettes(rig, src, coverage=coverage) if isinstance(src, S.Capsules) else
            S.render_silhouettes(rig, src) for src in sources]  # fmt: skip
    masks = [np.stack([s[c] for s in sils]) for c in range(len(rig))]
    vols = Carver(rig, grid).carve(masks)
    if artifacts is not None:
        rng = np.random.default_rng(seed)
        out = []
        for v in vols:
            lab = np.where(v.occupancy, 0, -1).astype(np.int8)
            out.append(artifacts.apply(v, lab, rng)[0])
        vols = out
    return vols


# ---------------------------------------------------------------------------------------------
# one clip


def _f(x):
    return None if x is None or not np.isfinite(x) else float(x)


def evaluate(name, motion, args, mh_body=None, log=print) -> dict:
    fps_seq = args.fps / args.every
    artifacts = S.ArtifactModel() if args.artifacts else None
    t = time.perf_counter()
    seq, sources = synthesize(motion, args.body, args.voxel_mm, artifacts, mh_body)
    vols = seq.volumes if args.cameras == 0 else carved_volumes(
        seq, sources, args.cameras, args.voxel_mm, artifacts, coverage=args.silhouette_coverage
    )
    t_synth = time.perf_counter() - t
    T = len(vols)
    cfg = nssjax.Config(retry_ghosts=not getattr(args, "no_retry_ghosts", False))
    rig = rig_for(seq, args.cameras) if args.cameras and getattr(args, "ghosts", False) else None
    t = time.perf_counter()
    warm = nssjax.run(vols[0], cfg, throw=False, cameras=rig)  # compiles this size bucket
    t_warm = time.perf_counter() - t
    row: dict = {"bvh": name, "frames": T, "fps": fps_seq, "synth_s": t_synth}
    sep = seq.separable
    row["separable_fraction"] = float(sep.mean())
    if getattr(args, "cv", False):
        frame_results = [nssjax.run(v, cfg, throw=False, cameras=rig) for v in vols]  # NSS once, every setting after

        def sequence(sc, posture=None):
            if posture is None:
                return sequence_pass(vols, frame_results, dataclasses.replace(cfg, sequence=sc), fps=fps_seq)
            reposed = [repose(r, posture) for r in frame_results]
            return sequence_pass(vols, reposed, dataclasses.replace(cfg, posture=posture, sequence=sc), fps=fps_seq)
    else:

        def sequence(sc):
            return nssjax.run_sequence(vols, dataclasses.replace(cfg, sequence=sc), fps=fps_seq, cameras=rig)

    if getattr(motion, "proportions", None) is not None and "~body" in name:
        row["stature_mm"] = S.stature_of(motion.proportions)
    try:
        motion_out = sequence(SequenceConfig())
    except NssjaxError as exc:  # no frame with a posture: nothing to score
        row.update(
            error=f"{type(exc).__name__}: {exc}", topology_success=0.0,
            topology_success_separable=0.0 if sep.any() else None, posture_coverage=0.0,
            mpjpe_mm=None, mpjpe_all_mm=None, bone_dir_err_deg_median=None, bone_length_cv=None,
            jitter_ratio=None, sec_per_frame=None, compile_s=t_warm, frames_detail=[],
        )  # fmt: skip
        if getattr(args, "cv", False):
            row["cv"] = _cv_scores(sequence, seq.joints, CV_GRIDS[args.cv_grid], None, log)
        return row
    before = None
    if args.refine:
        from nssjax.refine import RefineConfig, refine_motion, solver_named

        J0 = np.array(motion_out.joints)
        before = score_motion(J0, seq.joints)
        posed0 = np.all(np.isfinite(J0), axis=(1, 2))
        t = time.perf_counter()
        motion_out = refine_motion(motion_out, RefineConfig(solver=solver_named(args.refine)))
        row["refine_sec_per_frame"] = (time.perf_counter() - t) / T
        row["mpjpe_mm_before_refine"] = (
            _f(np.nanmean(before.joint_error_mm[posed0][:, _TARGET_COLS])) if posed0.any() else None
        )
        row["bone_dir_err_deg_median_before_refine"] = _f(before.bone_dir_median_deg())
    per_frame_s = np.array([r.timings["total"] for r in motion_out.results])
    topo = np.array([r.posture is not None for r in motion_out.results])
    J = np.array(motion_out.joints)
    posed = np.all(np.isfinite(J), axis=(1, 2))
    score = score_motion(J, seq.joints)
    err = score.joint_error_mm
    sec = float(np.median(per_frame_s))
    row.update(
        topology_success=float(topo.mean()),
        topology_success_separable=float(topo[sep].mean()) if sep.any() else None,
        posture_coverage=float(posed.mean()),
        measured_fraction=float(np.mean([f is Fill.MEASURED for f in motion_out.fill])),
        mpjpe_mm=_f(np.nanmean(err[posed][:, _TARGET_COLS])) if posed.any() else None,
        mpjpe_all_mm=_f(np.nanmean(err[posed])) if posed.any() else None,
        mpjpe_measured_mm=_f(np.nanmean(err[topo][:, _TARGET_COLS])) if topo.any() else None,
        bone_dir_err_deg_median=_f(score.bone_dir_median_deg()),
        bone_length_cv=_f(np.nanmean(score.bone_length_cv)),
        jitter_ratio=_f(score.jitter_ratio),
        sec_per_frame=sec,
        compile_s=max(t_warm - sec, 0.0),
        arm1_side=score.arm1_side,
        joint_error_mm_mean={n: _f(np.nanmean(err[:, i])) if posed.any() else None for i, n in enumerate(JOINT_NAMES)},
        bone_dir_err_deg_by_bone={b[0]: _f(np.nanmedian(score.bone_dir_error_deg[:, i])) for i, b in enumerate(BONES)},
        bone_length_mm={b[0]: _f(v) for b, v in zip(BONES, score.bone_length_mm, strict=True)},
        gt_bone_length_mm={b[0]: _f(v) for b, v in zip(BONES, score.gt_bone_length_mm, strict=True)},
        warm_up_status=warm.status.name,
    )  # fmt: skip
    if getattr(args, "cv", False):
        row["cv"] = _cv_scores(sequence, seq.joints, CV_GRIDS[args.cv_grid], row["mpjpe_mm"], log)
    row["frames_detail"] = [
        {
            "t": k,
            "separable": bool(sep[k]),
            "n_limbs": int(r.n_limbs),
            "topology": bool(topo[k]),
            "fill": motion_out.fill[k].name,
            "reason": motion_out.reasons[k],
            "seconds": float(per_frame_s[k]),
            "joint_error_mm": [_f(e) for e in err[k]],
            "bone_dir_err_deg": [_f(e) for e in score.bone_dir_error_deg[k]],
            **(
                {"bone_dir_err_deg_before_refine": [_f(e) for e in before.bone_dir_error_deg[k]]}
                if before is not None
                else {}
            ),
        }
        for k, r in enumerate(motion_out.results)
    ]
    return row


def _mpjpe(joints, truth) -> float | None:
    J = np.array(joints)
    posed = np.all(np.isfinite(J), axis=(1, 2))
    if not posed.any():
        return None
    err = score_motion(J, truth).joint_error_mm
    return _f(np.nanmean(err[posed][:, _TARGET_COLS]))


def evaluate_subjects(motions: list[tuple[str, object]], args, mh_body, alone: dict, log=print) -> list[dict]:
    """``--subjects 2``: every pair of consecutive clips in two-body scenes (module docstring); one row
    per body and scene."""
    from nssjax.synth.scenes import synthesize_scene

    if args.cameras and mh_body is not None:
        raise SystemExit("--subjects with --cameras renders capsule bodies only; use --body capsules or --cameras 0")
    vox = args.voxel_mm
    n = len(motions)
    pairs = [(motions[i], motions[(i + 1) % n]) for i in range(0, n, 2)] if n > 1 else []
    rows = []
    for (na, a), (nb, b) in pairs:
        T = min(a.n_frames, b.n_frames)
        a, b = a.subset(range(T)), b.subset(range(T))
        pa = a.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
        pb = b.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
        for kind, d in (("apart", args.subjects_apart_mm), ("side by side", args.subjects_near_mm)):
            off = np.r_[np.round((pa - pb + [d, 0.0]) / vox) * vox, 0.0]
            t0 = time.perf_counter()
            if args.cameras == 0:
                sc = synthesize_scene([a, b], [np.zeros(3), off], vox, body=mh_body)
                vols, rig = list(sc.volumes), None
                truth = [sc.subject_owners(t) for t in range(T)]
            else:
                sys.path.insert(0, str(Path(__file__).resolve().parent))
                from eval_subject_ghosts import carved_scene, truth_of

                sc, rig, vols, _ = carved_scene(a, b, off, argparse.Namespace(voxel_mm=vox, cameras=args.cameras))
                truth = truth_of(sc, vols)
            res = nssjax.run_sequence(vols, fps=sc.fps, subjects=2, cameras=rig, throw=False)
            wall = time.perf_counter() - t0
            n_tr = max(res.tracking.n_subjects, 1)
            for s, name in enumerate((na, nb)):
                votes = np.zeros(n_tr, dtype=np.int64)
                for asg, own in zip(res.tracking.assignment, truth, strict=True):
                    votes += np.bincount(asg[(own == s) & (asg >= 0)], minlength=n_tr)[:n_tr]
                tid = int(np.argmax(votes)) if votes.any() else -1
                row = {"pair": f"{na}+{nb}", "scene": kind, "subject": "AB"[s], "clip": name, "frames": T,
                       "touching_frames": int(np.sum(sc.touching)), "subjects_found": res.tracking.n_subjects,
                       "alone_mpjpe_mm": alone.get(name), "mpjpe_mm": None, "run_s": wall}  # fmt: skip
                if tid in res.ids:
                    i = res.ids.index(tid)
                    m = res.motions[i]
                    if getattr(m, "ok", True):
                        fr = np.asarray(res.frames[i])
                        row.update(mpjpe_mm=_mpjpe(m.joints, np.asarray(sc.joints[s])[fr]),
                                   tracked_frames=int(len(fr)), measured=int(sum(f is Fill.MEASURED for f in m.fill)))
                rows.append(row)
                log(f"  {row['pair']} {kind} {row['subject']}: {row['mpjpe_mm']} mm (alone {row['alone_mpjpe_mm']})")
    return rows


def subjects_table(rows: list[dict]) -> str:
    lines = ["| pair | scene | touching frames | subjects found | body | MPJPE mm (alone) | frames tracked "
             "| measured |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['pair']} | {r['scene']} | {r['touching_frames']} of {r['frames']} | "
                     f"{r['subjects_found']} | {r['subject']}: {r['clip']} | "
                     f"{_num(r['mpjpe_mm'])} ({_num(r['alone_mpjpe_mm'])}) | "
                     f"{r.get('tracked_frames', '-')} | {r.get('measured', '-')} |")  # fmt: skip
    for kind in dict.fromkeys(r["scene"] for r in rows):
        got = [r for r in rows
               if r["scene"] == kind and r["mpjpe_mm"] is not None and r["alone_mpjpe_mm"] is not None]  # fmt: skip
        if got:
            lines.append(f"\n{kind}: mean MPJPE {np.mean([r['mpjpe_mm'] for r in got]):.1f} mm against "
                         f"{np.mean([r['alone_mpjpe_mm'] for r in got]):.1f} alone ({len(got)} bodies; "
                         f"{sum(r['mpjpe_mm'] is None for r in rows if r['scene'] == kind)} without one)")  # fmt: skip
    return "\n".join(lines) + "\n"


def _key(v) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def _cv_scores(sequence, truth, grid: dict, default_mpjpe, log) -> dict:
    """``{choice: {value: MPJPE or None}}`` of one clip: the sequence pass with each value of each
    choice (the default's from the main run)."""
    defaults = SequenceConfig()
    out: dict = {}
    for choice, values in grid.items():
        out[choice] = {}
        for v in values:
            if v == _default(choice) and type(v) is type(_default(choice)):
                out[choice][_key(v)] = default_mpjpe
                continue
            try:
                if choice.startswith("posture."):
                    m = sequence(defaults, PostureConfig(**{choice.removeprefix("posture."): v}))
                else:
                    m = sequence(dataclasses.replace(defaults, **{choice: v}))
                out[choice][_key(v)] = _mpjpe(m.joints, truth)
            except NssjaxError as exc:
                log(f"  cv {choice}={v!r}: no motion ({exc})")
                out[choice][_key(v)] = None
    return out


def cross_validate(clips: list[dict], grid: dict) -> dict:
    """Leave-one-clip-out over ``clips`` (rows with ``cv``): per choice, the in-sample MPJPE of
    the default value and of the value best on all clips, and per held-out clip the value best
    on the other clips (frame-weighted MPJPE) and its MPJPE there."""
    rows = [c for c in clips if "cv" in c]
    out: dict = {}

    def err(c, choice, key):
        e = c["cv"][choice].get(key)
        return NO_MOTION_MM if e is None else float(e)

    def wmean(cs, choice, key):
        w = sum(c["frames"] for c in cs)
        return sum(err(c, choice, key) * c["frames"] for c in cs) / w if w else float("nan")

    for choice, values in grid.items():
        keys = [_key(v) for v in values]
        dkey = _key(_default(choice))
        folds = []
        for i, held in enumerate(rows):
            rest = rows[:i] + rows[i + 1 :]
            pick = min(keys, key=lambda k: (wmean(rest, choice, k), k != dkey)) if rest else dkey  # ties: the default
            folds.append({"clip": held["bvh"], "picked": pick, "mpjpe_mm": err(held, choice, pick),
                          "default_mpjpe_mm": err(held, choice, dkey)})  # fmt: skip
        w = sum(c["frames"] for c in rows)
        held_out = sum(f["mpjpe_mm"] * c["frames"] for f, c in zip(folds, rows, strict=True)) / w if w else None
        best = min(keys, key=lambda k: (wmean(rows, choice, k), k != dkey)) if rows else dkey
        out[choice] = {
            "values": keys, "default": dkey,
            "in_sample_default_mpjpe_mm": wmean(rows, choice, dkey) if rows else None,
            "best_on_all": best, "in_sample_best_mpjpe_mm": wmean(rows, choice, best) if rows else None,
            "held_out_mpjpe_mm": held_out,
            "held_out_max_clip_mpjpe_mm": max((f["mpjpe_mm"] for f in folds), default=None),
            "per_value_mpjpe_mm": {k: wmean(rows, choice, k) for k in keys} if rows else {},
            "folds": folds,
        }  # fmt: skip
    return out


def cv_table(cv: dict) -> str:
    lines = [
        "| choice | default | in-sample MPJPE (default) | best on all clips (in-sample MPJPE) "
        "| held-out MPJPE (leave-one-clip-out) | held-out worst clip | picked per fold | MPJPE per value (in-sample) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for choice, r in cv.items():
        picks = {}
        for f in r["folds"]:
            picks[f["picked"]] = picks.get(f["picked"], 0) + 1
        per = ", ".join(f"{k}: {_num(v)}" for k, v in r["per_value_mpjpe_mm"].items())
        lines.append(
            f"| {choice} | {r['default']} | {_num(r['in_sample_default_mpjpe_mm'])} | {r['best_on_all']} "
            f"({_num(r['in_sample_best_mpjpe_mm'])}) | {_num(r['held_out_mpjpe_mm'])} "
            f"| {_num(r['held_out_max_clip_mpjpe_mm'])} | {', '.join(f'{k} x{n}' for k, n in picks.items())} "
            f"| {per} |"
        )
    return "\n".join(lines) + "\n"


def cv_clip_table(cv: dict) -> str:
    """Per clip: the default's MPJPE and, per choice, the held-out MPJPE (the value picked on the
    other clips)."""
    choices = list(cv)
    if not choices:
        return ""
    head = ["clip", "default (in-sample)", *(f"held-out: {c}" for c in choices)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, f in enumerate(cv[choices[0]]["folds"]):
        cells = [f["clip"], _num(f["default_mpjpe_mm"])]
        for c in choices:
            g = cv[c]["folds"][i]
            cells.append(f"{_num(g['mpjpe_mm'])} ({g['picked']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# summaries and tables

KEYS = (
    "separable_fraction", "topology_success", "topology_success_separable", "posture_coverage", "mpjpe_mm",
    "bone_dir_err_deg_median", "bone_length_cv", "jitter_ratio", "sec_per_frame",
)  # fmt: skip


def summarize(clips: list[dict]) -> dict:
    """The clips' keys over all their frames: fractions and means frame-weighted (topology of
    separable frames weighted by separable frames), the bone-direction median pooled over all
    frames and bones."""
    out: dict = {"frames": int(sum(c["frames"] for c in clips)), "clips": len(clips)}

    def wmean(key, weight):
        pairs = [(c[key], weight(c)) for c in clips if c.get(key) is not None and weight(c) > 0]
        w = sum(p[1] for p in pairs)
        return float(sum(v * n for v, n in pairs) / w) if w > 0 else None

    n = lambda c: c["frames"]  # noqa: E731
    out["separable_fraction"] = wmean("separable_fraction", n)
    out["topology_success"] = wmean("topology_success", n)
    out["topology_success_separable"] = wmean(
        "topology_success_separable", lambda c: c["frames"] * c["separable_fraction"]
    )
    out["posture_coverage"] = wmean("posture_coverage", n)
    posed = lambda c: c["frames"] * c["posture_coverage"]  # noqa: E731
    for k in ("mpjpe_mm", "mpjpe_all_mm", "bone_length_cv", "jitter_ratio", "sec_per_frame", "compile_s"):
        out[k] = wmean(k, posed if k.startswith("mpjpe") else n)
    for suffix in ("", "_before_refine"):
        key = "bone_dir_err_deg" + suffix
        ang = [e for c in clips for f in c.get("frames_detail", []) for e in f.get(key, []) if e is not None]
        if suffix and not ang:
            continue
        out["bone_dir_err_deg_median" + suffix] = float(np.median(ang)) if ang else None
    if any("mpjpe_mm_before_refine" in c for c in clips):
        out["mpjpe_mm_before_refine"] = wmean("mpjpe_mm_before_refine", posed)
        out["refine_sec_per_frame"] = wmean("refine_sec_per_frame", n)
    return out


def _pct(x):
    if x is None:
        return "—"
    return f"{100 * x:.1f}%" if 0.995 <= x < 1.0 else f"{100 * x:.0f}%"  # 99.5% is not 100%


def _num(x, fmt=".1f"):
    return "—" if x is None else format(x, fmt)


def _cells(r) -> str:
    g = r.get
    return (
        f"{g('frames', 0)} | {_pct(g('separable_fraction'))} | {_pct(g('topology_success'))} "
        f"| {_pct(g('topology_success_separable'))} | {_pct(g('posture_coverage'))} | {_num(g('mpjpe_mm'))} "
        f"| {_num(g('mpjpe_all_mm'))} | {_num(g('bone_dir_err_deg_median'))} | {_num(g('bone_length_cv'), '.3f')} "
        f"| {_num(g('jitter_ratio'), '.2f')} | {_num(g('sec_per_frame'), '.2f')} | {_num(g('compile_s'), '.1f')} |"
    )


_HEAD = (
    "frames | separable | topology | topology (separable) | posture coverage | MPJPE target mm "
    "| MPJPE all mm | bone dir median deg | bone length CV | jitter ratio | s/frame | compile s |"
)


def clip_table(result: dict) -> str:
    lines = ["| clip | " + _HEAD, "|---" * (1 + _HEAD.count("|")) + "|"]
    for c in result["clips"]:
        lines.append(f"| {c['bvh']} | " + _cells(c))
    if result["summary"]:
        lines.append("| **all (frame-weighted)** | " + _cells(result["summary"]))
    for s in result.get("skipped", []):
        lines.append(f"| {s['bvh']} | skipped: {s['reason'][:160]} |")
    return "\n".join(lines) + "\n"


def config_label(cfg: dict) -> tuple[str, ...]:
    cams = "direct" if cfg["cameras"] == 0 else f"{cfg['cameras']} cameras"
    fps = f"{cfg['fps'] / cfg['every']:g}"
    return (cfg["body"], f"{cfg['voxel_mm']:g}", cams, "yes" if cfg["artifacts"] else "no", fps)


def target_check(cfg: dict, s: dict) -> str:
    """The issue's targets that apply to a configuration (at 25 mm, clean volumes): met or not."""
    if cfg["voxel_mm"] != 25 or cfg["artifacts"] or cfg["cameras"] not in (0, 8):
        return ""
    tg = TARGETS["direct" if cfg["cameras"] == 0 else "carved"]
    out = []
    for k, v in tg.items():
        got = s.get(k)
        ok = got is not None and (got >= v if k in ("topology_success_separable", "posture_coverage") else got <= v)
        out.append(f"{k} {'ok' if ok else 'MISSED'}")
    return "; ".join(out)


def config_table(results: list[dict]) -> str:
    lines = [
        "| body | voxel mm | volumes | artifacts | Hz | " + _HEAD + " targets |",
        "|---" * (6 + _HEAD.count("|")) + "|",
    ]
    for r in results:
        cfg, s = r["config"], r["summary"]
        lines.append("| " + " | ".join(config_label(cfg)) + " | " + _cells(s) + f" {target_check(cfg, s)} |")
    return "\n".join(lines) + "\n"


JOINT_GROUPS = (
    ("head", ("head",)), ("shoulders", ("arm1_root", "arm2_root")), ("elbows", ("arm1_bend", "arm2_bend")),
    ("wrists", ("arm1_wrist", "arm2_wrist")), ("hand ends", ("arm1_tip", "arm2_tip")),
    ("hips", ("leg1_root", "leg2_root")), ("knees", ("leg1_bend", "leg2_bend")), ("ankles", ("leg1_tip", "leg2_tip")),
)  # fmt: skip
"""Joint groups of the per-joint table (``--joints``): the model's joints, both sides pooled."""


def joints_table(result: dict) -> str:
    """Mean position error (mm) per joint group and clip, over the frames with a pose, from a
    result's ``frames_detail``; "target w/o wrists" leaves out the one target joint that no
    volume shows (the wrist does not bend in a voxelized arm: the model puts it at a fixed
    fraction of the forearm-and-hand)."""
    cfg = result.get("config", {})
    head = ["clip", "target", "target w/o wrists", *(g for g, _ in JOINT_GROUPS)]
    lines = [
        f"{cfg.get('body')} / {cfg.get('voxel_mm')} mm / "
        + ("direct" if not cfg.get("cameras") else f"{cfg['cameras']} cameras")
        + (" / artifacts" if cfg.get("artifacts") else ""),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    no_wrist = [j for j in TARGET_JOINTS if "wrist" not in j]
    for c in result.get("clips", []):
        E = np.array(
            [[np.nan if e is None else e for e in f["joint_error_mm"]] for f in c.get("frames_detail") or []],
            dtype=np.float64,
        ).reshape(-1, len(JOINT_NAMES))
        E = E[np.all(np.isfinite(E), axis=1)]
        if not len(E):
            lines.append(f"| {c['bvh']} | " + " | ".join(["—"] * (len(head) - 1)) + " |")
            continue

        def mean(names, E=E):
            return f"{float(np.mean(E[:, [JOINT_NAMES.index(n) for n in names]])):.0f}"

        cells = [mean(TARGET_JOINTS), mean(no_wrist), *(mean(js) for _, js in JOINT_GROUPS)]
        lines.append(f"| {c['bvh']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown(result: dict) -> str:
    m = result["meta"]
    return (
        f"# Accuracy: {' / '.join(config_label(result['config']))}\n\n`{m['command']}` "
        f"({m['machine']}, jax {m['jax']}, {m['wall_seconds']:.0f} s)\n\n"
        "MPJPE target = mean over frames with a pose of the position error of head, elbows, wrists, "
        "knees and ankles; MPJPE all = over the model's 17 joints.\n\n" + clip_table(result)
        + (
            "\n## Cross-validated choices (leave one clip out)\n\n" + cv_table(result["cv"]) + "\n"
            + cv_clip_table(result["cv"])
            if result.get("cv") else ""
        )
        + ("\n## Several subjects (--subjects 2)\n\n" + subjects_table(result["subjects"]) if result.get("subjects")
           else "")
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# command line


def clips(args):
    """(name, JointMotion or None, skip reason) of each requested clip, then the random bodies."""
    done = []
    for name, m, reason in _clips(args):
        if m is not None:
            done.append(m)
        yield name, m, reason
    n = int(getattr(args, "random_bodies", 0) or 0)
    if n and not done:
        yield "random bodies", None, "--random-bodies needs clips (--motions or --bvh) for the bodies to perform"
        return
    for m in S.random_bodies(done, n, seed=int(getattr(args, "body_seed", 0))) if n else ():
        problem = body_problem(m.joints)
        yield m.name, (m if problem is None else None), (None if problem is None else f"not a human's: {problem}")


def _clips(args):
    for name in args.motions or ():
        make = S.PROCEDURAL_MOTIONS.get(name)
        if make is None:
            yield name, None, f"no procedural motion {name!r}; known: {sorted(S.PROCEDURAL_MOTIONS)}"
            continue
        m = make(n_frames=args.max_frames, fps=args.fps)
        problem = body_problem(m.joints)
        if problem is not None:  # a body that is not a human's is refused, not scored
            yield name, None, f"not a human's proportions: {problem}"
            continue
        yield name, m.subset(range(0, m.n_frames, args.every)), None
    for path in args.bvh or ():
        try:
            m = bvh_motion(path, fps=args.fps, max_frames=args.max_frames)  # refuses a non-human body itself
        except (NssjaxError, OSError) as exc:
            yield Path(path).stem, None, f"{type(exc).__name__}: {exc}"
            continue
        problem = body_problem(m.joints)
        if problem is not None:
            yield Path(path).stem, None, f"not a human's proportions: {problem}"
            continue
        yield Path(path).stem, m.subset(range(0, m.n_frames, args.every)), None


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bvh", nargs="*", default=[], metavar="FILE", help="BVH clips")
    ap.add_argument("--motions", nargs="*", default=[], help="procedural motions: waving walking jumping_jacks")
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument("--body", choices=["capsules", "makehuman"], default="capsules")
    ap.add_argument("--cameras", type=int, default=0, help="0: direct voxelization; N: carve from an N-camera rig")
    ap.add_argument("--fps", type=float, default=10.0, help="clips are resampled to this rate")
    ap.add_argument("--max-frames", type=int, default=60, help="frames of each clip at --fps")
    ap.add_argument("--every", type=int, default=1, help="then keep every k-th frame (the sequence runs at fps/k)")
    ap.add_argument(
        "--silhouette-coverage", choices=["center", "any"], default="center",
        help="capsule silhouettes: pixels whose centre ray hits the body, or every pixel it touches",
    )  # fmt: skip
    ap.add_argument("--artifacts", action="store_true", help="perturb volumes with synth.ArtifactModel()")
    ap.add_argument("--makehuman", type=Path, default=SHARED / "bodymodel" / "makehuman", help="MakeHuman assets")
    ap.add_argument("--json", type=Path, help="results (required unless --collect)")
    ap.add_argument("--md", type=Path, help="Markdown table (default: beside --json)")
    ap.add_argument("--collect", nargs="+", type=Path, help="only tabulate the summaries of these result files")
    ap.add_argument("--joints", action="store_true", help="with --collect: per-joint error tables instead")
    ap.add_argument(
        "--refine", nargs="?", const="lm", default=None, choices=["lm", "gauss_newton", "dogleg", "lbfgsb"],
        help="refine the motion (nssjax.refine, this solver; default lm); the JSON then also carries the errors before",
    )  # fmt: skip
    ap.add_argument("--random-bodies", type=int, default=0, metavar="N",
                    help="also N bodies of randomized proportions, each performing one of the clips")
    ap.add_argument("--body-seed", type=int, default=0, help="the first random body's seed")
    ap.add_argument("--cv", action="store_true", help="leave-one-clip-out numbers for the sequence pass's choices")
    ap.add_argument("--cv-grid", choices=sorted(CV_GRIDS), default="default", help="the choices and values of --cv")
    ap.add_argument("--subjects", type=int, choices=[1, 2], default=1,
                    help="2: also pair consecutive clips into two-body scenes, each body scored (issue 26)")
    ap.add_argument("--subjects-apart-mm", type=float, default=2000.0, help="B beside A's pelvis, apart")
    ap.add_argument("--subjects-near-mm", type=float, default=650.0, help="B beside A's pelvis, side by side")
    ap.add_argument("--ghosts", action="store_true",
                    help="with --cameras N: the ghost-limb test against the virtual rig (run(..., cameras=rig)), as "
                         "nssjax run does with a capture record")
    ap.add_argument("--no-retry-ghosts", action="store_true", help="Config(retry_ghosts=False)")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv: list[str] | None = None) -> dict:
    args = parser().parse_args(argv)
    if args.collect:
        results = [json.loads(p.read_text()) for p in args.collect]
        if args.cv:  # one leave-one-clip-out over the clips of all the files (runs split across processes)
            rows = [c for r in results for c in r["clips"]]
            cv = cross_validate(rows, CV_GRIDS[args.cv_grid])
            merged = {"clips": rows, "skipped": [s for r in results for s in r.get("skipped", [])],
                      "summary": summarize(rows) if rows else {}, "cv": cv}  # fmt: skip
            text = (clip_table(merged) + "\n## Cross-validated choices (leave one clip out)\n\n" + cv_table(cv)
                    + "\n" + cv_clip_table(cv))  # fmt: skip
            if args.json:
                args.json.write_text(json.dumps({**merged, "sources": [str(p) for p in args.collect]}, indent=1))
            if args.md:
                args.md.write_text(text)
            else:
                print(text)
            return {"results": results, "cv": cv}
        text = "\n".join(joints_table(r) for r in results) if args.joints else config_table(results)
        if args.md:
            args.md.write_text(text)
        else:
            print(text)
        return {"results": results}
    if args.json is None:
        parser().error("--json is required")
    if args.cameras < 0 or args.every < 1 or args.max_frames < 1 or not args.fps > 0 or args.random_bodies < 0:
        parser().error("--cameras >= 0, --every >= 1, --max-frames >= 1, --fps > 0 and --random-bodies >= 0")
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    mh_body = None
    if args.body == "makehuman":
        from nssjax.synth.makehuman import load_makehuman

        mh_body = load_makehuman(args.makehuman)
    t0 = time.perf_counter()
    rows, skipped, motions = [], [], []
    for name, motion, reason in clips(args):
        if motion is None:
            skipped.append({"bvh": name, "reason": reason})
            log(f"{name}: skipped ({reason})")
            continue
        log(f"{name}: {motion.n_frames} frames ...")
        try:
            row = evaluate(name, motion, args, mh_body, log)
        except NssjaxError as exc:  # a clip the body or the rig cannot take
            skipped.append({"bvh": name, "reason": f"{type(exc).__name__}: {exc}"})
            log(f"{name}: skipped ({exc})")
            continue
        rows.append(row)
        motions.append((name, motion))
        log(f"| {name} | " + _cells(row) + f"  [{time.perf_counter() - t0:.0f} s]")
        if args.cv:  # the clips so far, so that a long run cut short still gives its clips to --collect --cv
            with atomic_open(args.json.with_suffix(".partial.json")) as fh:
                json.dump({"clips": rows, "skipped": skipped}, fh)
    cfg = {
        k: getattr(args, k)
        for k in ("voxel_mm", "body", "cameras", "fps", "max_frames", "every", "artifacts", "refine",
                  "silhouette_coverage", "random_bodies", "body_seed", "cv", "cv_grid", "subjects", "ghosts",
                  "no_retry_ghosts")
    }
    argv_s = " ".join(argv if argv is not None else sys.argv[1:])
    meta = {
        "command": f"python experiments/eval_accuracy.py {argv_s}",
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "jax": __import__("jax").__version__,
        "wall_seconds": time.perf_counter() - t0,
    }
    summary = summarize(rows) if rows else {}
    result = {"meta": meta, "config": cfg, "clips": rows, "skipped": skipped, "summary": summary}
    if args.cv:
        result["cv"] = cross_validate(rows, CV_GRIDS[args.cv_grid])
    if args.subjects == 2:
        result["subjects"] = evaluate_subjects(motions, args, mh_body, {r["bvh"]: r["mpjpe_mm"] for r in rows}, log)
        result["meta"]["wall_seconds"] = time.perf_counter() - t0
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))
    (args.md or args.json.with_suffix(".md")).write_text(markdown(result))
    return result


if __name__ == "__main__":
    main()
