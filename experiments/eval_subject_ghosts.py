"""Ghosts of the visual hull between two people (issue 26): how many there are, and the component
test that keeps them out of the subjects (``TrackConfig.ghost_threshold``), chosen by leave-one-pair-out.

Scenes: two capsule bodies driven by two clips (procedural and the shared BVH clips), standing
side by side (``--apart-mm`` along x) or one diagonally in front of the other (x and y offsets),
rendered by a three-sided rig of ``--cameras`` cameras around both (``synth.three_sided_rig``) and
carved on the scene's own grid (a box over both bodies grown by 500 mm, down to the floor). Truth:
the directly voxelized bodies on that grid; a carved voxel more than one voxel (26-neighbourhood)
from every body voxel is a *ghost voxel*; a component of the carved frame is a *ghost* when most of
its voxels are ghost voxels.

Per component of at least ``TrackConfig.min_body_mm3``: its exclusivity in its best camera, before
any removal (``skeleton.ghosts.limb_exclusivity`` with components for limbs) and its truth. The
threshold: leave-one-pair-out over the pairs of clips (for each pair, the threshold that classifies
the other pairs' components best -- balanced accuracy, ties to the middle of the best interval --
scored on the held-out pair), on the body-sized components (what the tracker tests; smaller pieces
are dropped by their size first, and their exclusivity is reported apart). Then ``track_subjects``
on the carved frames without the test and with the held-out threshold: subjects found (truth 2),
ghost voxels inside subjects, body voxels removed, identity switches. For the scenes at the
``--motions`` distances of the first ``--motion-pairs`` pairs, also the motions: MPJPE per subject.

    python experiments/eval_subject_ghosts.py --frames 8 --md experiments/results/subject_ghosts.md
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

import nssjax
import nssjax.synth as S
from nssjax.capture import Carver
from nssjax.capture.carving import VoxelGrid
from nssjax.evaluation import TARGET_JOINTS, score_motion
from nssjax.io.atomic import atomic_open
from nssjax.kinematics.model import JOINT_NAMES
from nssjax.pipeline import footprints
from nssjax.sequence.bodies import _components
from nssjax.sequence.subjects import TrackConfig, track_subjects
from nssjax.skeleton.ghosts import limb_exclusivity
from nssjax.synth.body import body_capsules
from nssjax.synth.scenes import _placed, synthesize_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_subjects import PAIRS as SUBJECT_PAIRS  # noqa: E402  (the pairs of eval_subjects.py, and one more)
from eval_subjects import clip  # noqa: E402

PAIRS = (*SUBJECT_PAIRS, ("jumping_jacks", "fair1_zombie"))
LAYOUTS = {"side by side": (1.0, 0.0), "diagonal": (0.7, 0.7)}
COLS = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]
MIN_PIECE = 8
"""Components of at least this many voxels are samples of the exclusivity test (smaller: specks)."""
_BOX_26 = np.ones((3, 3, 3), dtype=bool)


def carved_scene(a, b, offset_b, args):
    """The scene voxelized directly on a box grown by 500 mm (truth), and carved on the same grid
    from the rig's silhouettes of both bodies' capsules."""
    T = min(a.n_frames, b.n_frames)
    J = _placed([a, b], [np.zeros(3), offset_b], [0.0, 0.0], T)
    caps = [[body_capsules(J[s, t], m.proportions) for t in range(T)] for s, m in enumerate((a, b))]
    bb = np.stack([c.bounds() for row in caps for c in row])
    lo = np.r_[bb[:, 0, :2].min(axis=0) - 500.0, 0.0]
    hi = np.r_[bb[:, 1, :2].max(axis=0) + 500.0, bb[:, 1, 2].max() + 300.0]
    sc = synthesize_scene([a, b], [np.zeros(3), offset_b], args.voxel_mm, box=np.stack([lo, hi]))
    size = np.maximum(np.array([4000.0, 4000.0, 2500.0]), hi - lo)
    centre = (lo + hi) / 2
    box_lo = np.r_[centre[:2] - size[:2] / 2, 0.0]
    rig = S.three_sided_rig(args.cameras, bounds=(box_lo, box_lo + size))
    alone = [[np.stack([S.render_capsules(cam, caps[s][t]) for t in range(T)]) for cam in rig] for s in range(2)]
    masks = [alone[0][c] | alone[1][c] for c in range(len(rig))]
    v0 = sc.volumes[0]
    grid = VoxelGrid(tuple(v0.shape), np.asarray(v0.voxel_size), np.asarray(v0.origin))
    carved = Carver(rig, grid).carve(masks)
    return sc, rig, carved, alone


def truth_of(sc, carved):
    """Per frame and carved voxel: the body it belongs to (nearest body voxel within one voxel; -1: a
    ghost voxel)."""
    out = []
    for t, vol in enumerate(carved):
        own = np.asarray(sc.owners[t])
        occ = own != -1
        _, near = ndimage.distance_transform_edt(~occ, return_indices=True)
        dist = ndimage.distance_transform_edt(~occ)
        idx = vol.indices()
        ni = near[:, idx[:, 0], idx[:, 1], idx[:, 2]]
        o = own[ni[0], ni[1], ni[2]].astype(np.int64)
        o[o < 0] = 0  # a voxel inside both bodies: either
        o[dist[idx[:, 0], idx[:, 1], idx[:, 2]] > np.sqrt(3) + 1e-6] = -1
        out.append(o)
    return out


def component_samples(sc, rig, carved, truth, min_body_mm3) -> list[dict]:
    """Every component of at least ``MIN_PIECE`` voxels of every carved frame: its size, whether it is
    body-sized (what the tracker keeps), its ghost share and its exclusivity in its best camera among
    all such components."""
    rows = []
    for t, vol in enumerate(carved):
        comp, n, _ = _components(vol, MIN_PIECE)
        if n == 0:
            continue
        body = comp >= 0
        uv, radius = footprints(rig, vol.points()[body], float(np.max(vol.voxel_size)))
        ex = limb_exclusivity(uv, radius, comp[body], n).max(axis=0) if n > 1 else np.ones(1)
        big = int(np.ceil(min_body_mm3 / vol.voxel_volume_mm3))
        for j in range(n):
            o = truth[t][comp == j]
            rows.append({"frame": t, "voxels": int(len(o)), "body_size": bool(len(o) >= big),
                         "ghost_share": float(np.mean(o < 0)), "ghost": bool(np.mean(o < 0) > 0.5),
                         "bodies": int(len(np.unique(o[o >= 0]))), "exclusivity": float(ex[j])})  # fmt: skip
    return rows


def _ghosts_in(samples, which) -> int:
    return sum(round(x["ghost_share"] * x["voxels"]) for x in samples if which(x))


def ghost_accounting(sc, carved, truth, samples, min_body_mm3) -> dict:
    """Where the ghost voxels are, summed over the frames: in pieces too small for a body (the tracker
    drops them), in body-sized ghost pieces (the component test's), or attached to a body's component;
    and the frames whose two bodies one component holds though they do not touch (a ghost bridge)."""
    small = sum(int(np.count_nonzero(o < 0)) for o in truth) - sum(
        round(x["ghost_share"] * x["voxels"]) for x in samples if x["voxels"] >= MIN_PIECE)
    out = {"ghost_voxels": sum(int(np.count_nonzero(o < 0)) for o in truth),
           "body_voxels": sum(int(np.count_nonzero(o >= 0)) for o in truth),
           "in_specks": int(small),
           "in_small_pieces": _ghosts_in(samples, lambda x: x["ghost"] and not x["body_size"]),
           "in_body_sized_pieces": _ghosts_in(samples, lambda x: x["ghost"] and x["body_size"]),
           "attached": _ghosts_in(samples, lambda x: not x["ghost"])}  # fmt: skip
    bridged = [t for t in range(len(carved)) if not sc.touching[t]
               and any(x["frame"] == t and x["bodies"] == 2 for x in samples)]  # fmt: skip
    out["bridged_frames"] = bridged
    return out


def best_threshold(samples: list[dict]) -> tuple[float, float]:
    """The threshold (ghost when exclusivity < it) of best balanced accuracy; ties: the middle of the
    best interval."""
    ex = np.array([s["exclusivity"] for s in samples], dtype=np.float64)
    g = np.array([s["ghost"] for s in samples], dtype=bool)
    if not len(ex):  # nothing to learn from (one pair given): the default
        return TrackConfig().ghost_threshold, float("nan")
    cands = np.unique(np.r_[0.0, ex, 1.0 + 1e-9])
    mids = np.r_[0.0, (cands[:-1] + cands[1:]) / 2, 1.0]
    acc = np.array([balanced(ex, g, th) for th in mids])
    best = np.flatnonzero(acc >= np.nanmax(acc) - 1e-12)
    return float((mids[best[0]] + mids[best[-1]]) / 2), float(np.nanmax(acc))


def balanced(ex, g, th) -> float:
    pred = ex < th
    parts = [np.mean(pred[g]) if g.any() else None, np.mean(~pred[~g]) if (~g).any() else None]
    parts = [p for p in parts if p is not None]
    return float(np.mean(parts)) if parts else float("nan")


def tracking_row(sc, rig, carved, truth, threshold, both_ways: bool = False) -> dict:
    cfg = TrackConfig(ghost_threshold=threshold, both_ways=both_ways)
    tr = track_subjects(carved, cfg, cameras=rig if threshold > 0 else None)
    in_subject_ghost = sum(int(np.count_nonzero((a >= 0) & (o < 0))) for a, o in zip(tr.assignment, truth, strict=True))
    body_lost = sum(int(np.count_nonzero((a < 0) & (o >= 0))) for a, o in zip(tr.assignment, truth, strict=True))
    body = sum(int(np.count_nonzero(o >= 0)) for o in truth)
    ghost = sum(int(np.count_nonzero(o < 0)) for o in truth)
    # identities: each true body's voxels, frame by frame, go mostly to one tracked subject
    match = np.full((2, len(carved)), -1)
    for t, (a, o) in enumerate(zip(tr.assignment, truth, strict=True)):
        for s in range(2):
            got = a[(o == s) & (a >= 0)]
            if len(got):
                match[s, t] = int(np.argmax(np.bincount(got)))
    switches = sum(int(np.count_nonzero(np.diff(m[m >= 0]) != 0)) for m in match)
    merges = int(sum(match[0, t] >= 0 and match[0, t] == match[1, t] for t in range(len(carved))))
    return {"threshold": threshold, "both_ways": both_ways, "subjects_found": tr.n_subjects, "ghost_voxels": ghost,
            "body_voxels": body,
            "ghost_voxels_in_subjects": in_subject_ghost, "body_voxels_left_out": body_lost,
            "ghost_voxels_removed_by_test": int(np.sum(tr.ghost_voxels)), "switches": switches,
            "merges": merges}  # fmt: skip


def _mpjpe(joints, gt) -> float | None:
    err = score_motion(np.asarray(joints), gt).joint_error_mm[:, COLS]
    return float(np.nanmean(err)) if np.isfinite(err).any() else None


def motion_rows(sc, rig, carved, truth, masks_alone) -> dict:
    """Per subject MPJPE: each body carved alone through the same rig (the single-body number), and the
    two-body scene through ``run_sequence(..., subjects=2)`` without and with the cameras (with: the
    component test and each subject's ghost-limb test). A tracked subject is scored against the body
    holding most of its voxels."""
    v0 = carved[0]
    grid = VoxelGrid(tuple(v0.shape), np.asarray(v0.voxel_size), np.asarray(v0.origin))
    out: dict = {"alone": []}
    for s, masks in enumerate(masks_alone):
        vols = Carver(rig, grid).carve(masks)
        m = nssjax.run_sequence(vols, fps=sc.fps, cameras=rig, throw=False)
        out["alone"].append(_mpjpe(m.joints, sc.joints[s]) if getattr(m, "ok", True) else None)
    for label, cams in (("without cameras", None), ("with cameras", rig)):
        t0 = time.perf_counter()
        res = nssjax.run_sequence(carved, fps=sc.fps, subjects=2, cameras=cams, throw=False)
        rows = []
        for i, sid in enumerate(res.ids):
            own = np.concatenate([o[a == sid] for a, o in zip(res.tracking.assignment, truth, strict=True)])
            own = own[own >= 0]
            body = int(np.argmax(np.bincount(own, minlength=2))) if len(own) else -1
            m = res.motions[i]
            err = None
            if body >= 0 and getattr(m, "ok", True):
                err = _mpjpe(m.joints, np.asarray(sc.joints[body])[np.asarray(res.frames[i])])
            rows.append({"body": body, "mpjpe_mm": err, "frames": int(len(res.frames[i]))})
        out[label] = {"subjects": rows, "found": res.tracking.n_subjects, "run_s": time.perf_counter() - t0}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--voxel-mm", type=float, default=50.0)
    ap.add_argument("--cameras", type=int, default=4)
    ap.add_argument("--apart-mm", type=float, nargs="+", default=[800.0, 1200.0, 1600.0],
                    help="pelvis to pelvis distances (mm) of the scenes")
    ap.add_argument("--motions", type=float, nargs="*", default=[1600.0],
                    help="the distances whose scenes are also run into motions (MPJPE per subject)")
    ap.add_argument("--motion-pairs", type=int, default=3, help="... of the first N pairs")
    ap.add_argument("--pairs", nargs="*", default=None, help="A+B clip pairs (default: the built-in six)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--md", default=None)
    args = ap.parse_args(argv)
    pairs = [tuple(p.split("+")) for p in args.pairs] if args.pairs else list(PAIRS)
    t0 = time.perf_counter()
    scenes = []
    for name_a, name_b in pairs:
        a, b = clip(name_a, args.frames, args.fps), clip(name_b, args.frames, args.fps)
        T = min(a.n_frames, b.n_frames)
        a, b = a.subset(range(T)), b.subset(range(T))
        pa = a.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
        pb = b.joints[:, S.JOINTS.index("pelvis"), :2].mean(axis=0)
        for layout, (fx, fy) in LAYOUTS.items():
            for apart in args.apart_mm:
                off = np.r_[pa - pb + apart * np.array([fx, fy]), 0.0]
                off = np.round(off / args.voxel_mm) * args.voxel_mm
                sc, rig, carved, alone = carved_scene(a, b, off, args)
                truth = truth_of(sc, carved)
                samples = component_samples(sc, rig, carved, truth, TrackConfig().min_body_mm3)
                acc = ghost_accounting(sc, carved, truth, samples, TrackConfig().min_body_mm3)
                scenes.append({"pair": f"{name_a}+{name_b}", "layout": layout, "apart_mm": apart, "frames": T,
                               "touching_frames": int(np.sum(sc.touching)), "ghosts": acc, "samples": samples,
                               "_data": (sc, rig, carved, truth, alone)})  # fmt: skip
                print(f"{name_a}+{name_b} {layout} {apart:g}: {len(samples)} pieces, "
                      f"{sum(x['ghost'] for x in samples)} ghosts, {acc} ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)  # fmt: skip
    # the threshold is chosen on what the tracker tests: components of a body's size (smaller ones are
    # dropped by their size before the test)
    def tested(sc):
        return [s for s in sc["samples"] if s["body_size"]]

    all_samples = [s for sc in scenes for s in tested(sc)]
    chosen_all, acc_all = best_threshold(all_samples)
    pair_names = sorted({sc["pair"] for sc in scenes}, key=[f"{a}+{b}" for a, b in pairs].index)
    held = {}
    for p in pair_names:
        train = [s for sc in scenes if sc["pair"] != p for s in tested(sc)]
        test = [s for sc in scenes if sc["pair"] == p for s in tested(sc)]
        th, acc_train = best_threshold(train)
        ex = np.array([s["exclusivity"] for s in test], dtype=np.float64)
        g = np.array([s["ghost"] for s in test], dtype=bool)
        held[p] = {"threshold": th, "train_balanced_accuracy": acc_train,
                   "held_out_balanced_accuracy": balanced(ex, g, th),
                   "held_out_at_default": balanced(ex, g, TrackConfig().ghost_threshold),
                   "components": int(len(test)), "ghosts": int(g.sum())}  # fmt: skip
    for sc in scenes:
        s_, rig, carved, truth, alone = sc.pop("_data")
        th = held[sc["pair"]]["threshold"]
        sc["tracking"] = [tracking_row(s_, rig, carved, truth, 0.0), tracking_row(s_, rig, carved, truth, th)]
        if abs(th - TrackConfig().ghost_threshold) > 1e-9:
            sc["tracking"].append(tracking_row(s_, rig, carved, truth, TrackConfig().ghost_threshold))
        sc["tracking"].append(tracking_row(s_, rig, carved, truth, TrackConfig().ghost_threshold, both_ways=True))
        if sc["apart_mm"] in args.motions and sc["pair"] in pair_names[: args.motion_pairs]:
            sc["motions"] = motion_rows(s_, rig, carved, truth, alone)
            print(f"motions {sc['pair']} {sc['layout']} {sc['apart_mm']:g}: {sc['motions']}", file=sys.stderr,
                  flush=True)  # fmt: skip
    result = {
        "command": "python experiments/eval_subject_ghosts.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{platform.machine()}, {platform.python_version()}", "seconds": time.perf_counter() - t0,
        "settings": {k: getattr(args, k) for k in ("frames", "fps", "voxel_mm", "cameras", "apart_mm", "motions")},
        "default_threshold": TrackConfig().ghost_threshold, "threshold_all": chosen_all, "accuracy_all": acc_all,
        "held_out": held, "scenes": scenes,
    }  # fmt: skip
    if args.json:
        with atomic_open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    if args.md:
        with atomic_open(args.md, "w") as f:
            f.write(markdown(result))
    print(markdown(result))
    return result


def markdown(r: dict) -> str:
    s = r["settings"]
    apart = ", ".join(f"{a:g}" for a in s["apart_mm"])
    lines = [
        "# Ghosts of the visual hull between two people (issue 26)", "",
        f"`{r['command']}` ({r['machine']}, {r['seconds']:.0f} s). Capsule bodies, two clips per scene, "
        f"{s['frames']} frames at {s['fps']:g} Hz, pelvis {apart} mm apart (side by side along x, or "
        f"diagonal), carved at {s['voxel_mm']:g} mm from a three-sided rig of {s['cameras']} cameras. A ghost "
        "voxel: carved, more than one voxel from both bodies; a ghost piece: a component most of whose voxels "
        f"are ghost voxels; pieces of fewer than {MIN_PIECE} voxels are specks.", "",
        "## Where the ghost voxels are (summed over the frames)", "",
        "| pair | layout | apart mm | body voxels | ghost voxels | in specks | in small pieces (dropped by size) | "
        "in body-sized ghost pieces | attached to a body | frames bridged (not touching) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for sc in r["scenes"]:
        g = sc["ghosts"]
        lines.append(
            f"| {sc['pair']} | {sc['layout']} | {sc['apart_mm']:g} | {g['body_voxels']} | {g['ghost_voxels']} | "
            f"{g['in_specks']} | {g['in_small_pieces']} | {g['in_body_sized_pieces']} | {g['attached']} | "
            f"{len(g['bridged_frames'])} of {sc['frames'] - sc['touching_frames']} |"
        )
    def ex(ghost, big):
        return [x["exclusivity"] for sc in r["scenes"] for x in sc["samples"]
                if x["ghost"] == ghost and x["body_size"] == big]  # fmt: skip

    def q(v, k):
        return f"{np.percentile(v, k):.2f}" if v else "-"

    lines += ["", "## The exclusivity test", "",
              "Exclusivity in the best camera (the share of a piece's footprint no other piece covers):", "",
              "| pieces | count | min | 5th pct | median | 95th pct | max |", "|---|---|---|---|---|---|---|"]
    for label, ghost, big in (("bodies (body-sized)", False, True), ("ghosts, body-sized", True, True),
                              ("ghosts, smaller (dropped by size)", True, False),
                              ("body pieces, smaller", False, False)):  # fmt: skip
        v = ex(ghost, big)
        lines.append(f"| {label} | {len(v)} | {q(v, 0)} | {q(v, 5)} | {q(v, 50)} | {q(v, 95)} | {q(v, 100)} |")
    lines += [
        "", "Leave one pair out, on the body-sized pieces (what the tracker tests):", "",
        "| held-out pair | pieces | ghosts | threshold (from the others) | balanced accuracy, others | held out | "
        "held out at the default |",
        "|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name, h in r["held_out"].items():
        lines.append(
            f"| {name} | {h['components']} | {h['ghosts']} | {h['threshold']:.3f} | "
            f"{h['train_balanced_accuracy']:.3f} | {h['held_out_balanced_accuracy']:.3f} | "
            f"{h['held_out_at_default']:.3f} |"
        )
    ho = [h["held_out_balanced_accuracy"] for h in r["held_out"].values()]
    lines += [
        "", f"Held-out balanced accuracy, mean over pairs: **{np.nanmean(ho):.3f}**; on all pairs the best threshold "
        f"is {r['threshold_all']:.3f} ({r['accuracy_all']:.3f}); the default `TrackConfig.ghost_threshold` is "
        f"{r['default_threshold']:g}.", "",
        "## Tracking on the carved frames: without the test, with the held-out threshold (and the default); "
        "forward, and both ways (`TrackConfig.both_ways`, the default: the backward pass where fewer subjects "
        "appear after its start)", "",
        "| pair | layout | apart mm | threshold | passes | subjects found (truth 2) | ghost voxels in subjects | "
        "removed as ghosts | body voxels left out | switches | merges |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for sc in r["scenes"]:
        for t in sc["tracking"]:
            lines.append(
                f"| {sc['pair']} | {sc['layout']} | {sc['apart_mm']:g} | {t['threshold']:.3f} | "
                f"{'both ways' if t.get('both_ways') else 'forward'} | {t['subjects_found']} | "
                f"{t['ghost_voxels_in_subjects']} | {t['ghost_voxels_removed_by_test']} | "
                f"{t['body_voxels_left_out']} | {t['switches']} | {t['merges']} |"
            )
    lines += [
        "", "## Motions: MPJPE per subject (mm; head, elbows, wrists, knees, ankles)", "",
        "Each body carved alone through the same rig (with its cameras: the ghost-limb test) against the "
        "two-body scene through `run_sequence(..., subjects=2)` without and with the cameras.", "",
        "| pair | layout | apart mm | alone A, B | scene without cameras: found, A, B | with cameras: found, A, B |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for sc in r["scenes"]:
        m = sc.get("motions")
        if not m:
            continue

        def per_body(run):
            by = {x["body"]: x["mpjpe_mm"] for x in run["subjects"]}
            return f"{run['found']}, " + ", ".join(_f(by.get(k)) for k in (0, 1))

        lines.append(f"| {sc['pair']} | {sc['layout']} | {sc['apart_mm']:g} | {', '.join(_f(x) for x in m['alone'])} | "
                     f"{per_body(m['without cameras'])} | {per_body(m['with cameras'])} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _f(x) -> str:
    return "-" if x is None else f"{x:.1f}"


if __name__ == "__main__":
    main()
