"""The human-proportion rule's leg-to-torso ratio (``kinematics.proportions.LEG_TO_TORSO``) by leave-one-clip-out.

``nssjax.run`` refuses a posture whose legs are shorter than ``LEG_TO_TORSO`` x its torso: limbs
fused to the body can join into five limbs with the chest and the pelvis swapped. On carved
hulls the thighs merge (a 4-camera hull fills the gap between them), which moves the pelvis's
branching node down: the torso grows and the legs shrink, and right postures get refused.

Samples: every frame whose first curve (after the ghost test, for carved frames) gives a posture
before the proportion rule, with its truth: *right* when its head lies within 250 mm of the true
head, its chest nearer the true neck than the true pelvis and its pelvis nearer the true pelvis
than the true neck, and each leg's tip within 300 mm of an ankle. Clips: the capsule body and the
MakeHuman mesh on the shared BVH clips and the procedural motions, voxelized directly, carved by
4 cameras around it (``synth.ring_rig``, the shared recording's layout) and by the accuracy
harness's 8-camera three-sided rig. The shared real recording (34 frames,
25 mm, its shared masks) has no joint truth: its frames get the upright truth (head above the
chest, chest above the pelvis, both leg tips below the pelvis), scored as one held-out clip.

For each held-out clip the ratio that classifies the other clips' postures best (balanced
accuracy; ties to the middle of the best interval; the other rules as they are) is scored on
it.

    python experiments/eval_proportions.py --frames 8 --md experiments/results/proportions.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import eval_accuracy as EA  # noqa: E402
import eval_ghosts as EG  # noqa: E402

import nssjax  # noqa: E402
import nssjax.synth as S  # noqa: E402
from nssjax.kinematics.model import JOINT_NAMES, joint_positions  # noqa: E402
from nssjax.kinematics.posture import posture  # noqa: E402
from nssjax.kinematics.proportions import LEG_TO_TORSO, human_proportions  # noqa: E402
from nssjax.synth.bvh_body import bvh_motion  # noqa: E402

GRID = np.round(np.arange(0.40, 1.41, 0.02), 2)
J = JOINT_NAMES.index
G = S.JOINTS.index


def _candidate(res):
    """The posture of a result's curve before the proportion rule (None: no five-limb posture)."""
    if res.posture is not None:
        return res.posture
    if res.posture_error and res.posture_error.startswith("posture refused"):
        return posture(res.skeleton, res.embedding.points)
    return None


def _right(P, gt) -> bool:
    j = joint_positions(P.segments)
    d = np.linalg.norm
    ok = d(j[J("head")] - gt[G("head")]) < 250.0
    ok &= d(j[J("chest")] - gt[G("neck")]) < d(j[J("chest")] - gt[G("pelvis")])
    ok &= d(j[J("pelvis")] - gt[G("pelvis")]) < d(j[J("pelvis")] - gt[G("neck")])
    ankles = gt[[G("l_ankle"), G("r_ankle")]]
    for tip in ("leg1_tip", "leg2_tip"):
        ok &= np.min(d(ankles - j[J(tip)], axis=1)) < 300.0
    return bool(ok)


def _upright(P) -> bool:
    j = joint_positions(P.segments)
    z = j[:, 2]
    return bool(
        z[J("head")] > z[J("chest")] > z[J("pelvis")] and max(z[J("leg1_tip")], z[J("leg2_tip")]) < z[J("pelvis")]
    )


def _accepts(P, ratio: float) -> bool:
    return human_proportions(P, leg_to_torso=float(ratio)) is None


def _samples(vols, truth, rig) -> list[dict]:
    out = []
    cfg = nssjax.Config(retry_topology=False)
    for t, v in enumerate(vols):
        r = nssjax.run(v, cfg, throw=False, cameras=rig)
        P = _candidate(r)
        if P is None:
            continue
        label = _upright(P) if truth is None else _right(P, truth[t])
        out.append({"frame": t, "right": label, "accepts": [_accepts(P, x) for x in GRID]})
    return out


def _real(voxel) -> list[dict]:
    vols, rig = EG.real_volumes(voxel)
    return _samples(vols, None, rig)


def balanced(acc: np.ndarray, right: np.ndarray) -> float:
    tpr = np.mean(acc[right]) if right.any() else 1.0
    tnr = np.mean(~acc[~right]) if (~right).any() else 1.0
    return 0.5 * (tpr + tnr)


def choose(samples) -> float:
    A = np.array([s["accepts"] for s in samples])
    R = np.array([s["right"] for s in samples])
    sc = np.array([balanced(A[:, i], R) for i in range(len(GRID))])
    best = np.flatnonzero(sc >= sc.max() - 1e-12)
    return float(GRID[best[len(best) // 2]])


def synthetic_clips(frames: int, voxel: float, bodies, rigs):
    """``(name, volumes, truth joints, rig or None)`` of every shared BVH clip and procedural motion
    (``frames`` at 10 Hz) on each body, voxelized directly (``"direct"``), carved by 4 cameras around
    (``"ring4"``) or by the harness's N-camera rig (``"N"``); a clip that does not map is skipped
    with a line saying why."""
    motions = {p.stem: (lambda p=p: bvh_motion(p, fps=10.0, max_frames=frames)) for p in
               sorted((EA.SHARED / "bvh").glob("*.bvh"))}  # fmt: skip
    for name in ("waving", "walking", "jumping_jacks"):
        motions[name] = lambda name=name: S.PROCEDURAL_MOTIONS[name](n_frames=frames, fps=10.0)
    mh = None
    if "makehuman" in bodies:
        from nssjax.synth.makehuman import load_makehuman

        mh = load_makehuman()
    for body in bodies:
        for name, make in motions.items():
            try:
                seq, sources = EA.synthesize(make(), body, voxel, None, mh)
            except Exception as exc:  # a clip that does not map is reported, not fatal
                print(f"{name} {body}: skipped ({exc})", flush=True)
                continue
            truth = [f.joints for f in seq.frames]
            for kind in rigs:
                key = f"{name}, {body} ({kind})"
                if kind == "direct":
                    yield key, seq.volumes, truth, None
                elif kind == "ring4":
                    rig = EG.ring_rig(seq, 4)
                    yield key, EG.carved(seq, sources, rig, voxel), truth, rig
                else:
                    rig = EA.rig_for(seq, int(kind))
                    yield key, EA.carved_volumes(seq, sources, int(kind), voxel, None), truth, rig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--voxel-mm", type=float, default=25.0)
    ap.add_argument("--bodies", nargs="+", default=["capsules", "makehuman"], choices=["capsules", "makehuman"])
    ap.add_argument(
        "--rigs", nargs="+", default=["direct", "ring4", "8"],
        help="direct: voxelized; ring4: 4 cameras around (synth.ring_rig); N: the harness's N-camera three-sided rig",
    )  # fmt: skip
    ap.add_argument("--json", type=Path, default=HERE / "results" / "proportions.json")
    ap.add_argument("--md", type=Path, default=HERE / "results" / "proportions.md")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    clips: dict[str, list[dict]] = {}
    for key, vols, truth, rig in synthetic_clips(args.frames, args.voxel_mm, args.bodies, args.rigs):
        clips[key] = _samples(vols, truth, rig)
        print(key, len(clips[key]), sum(not s["right"] for s in clips[key]), "wrong",
              f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
    clips["pose2sim_balancing (real, upright truth)"] = _real(args.voxel_mm)
    rows = []
    names = list(clips)
    cur = LEG_TO_TORSO
    ci = int(np.argmin(np.abs(GRID - cur)))
    for held in names:
        x = choose([s for n in names if n != held for s in clips[n]])
        te = clips[held]
        if not te:
            continue
        A = np.array([s["accepts"] for s in te])
        R = np.array([s["right"] for s in te])
        i = int(np.flatnonzero(GRID == x)[0])
        rows.append({
            "clip": held, "postures": len(te), "right": int(R.sum()), "ratio": x,
            "held_out": balanced(A[:, i], R), "at_current": balanced(A[:, ci], R),
            "right_refused": int((~A[:, i] & R).sum()), "wrong_accepted": int((A[:, i] & ~R).sum()),
            "right_refused_current": int((~A[:, ci] & R).sum()), "wrong_accepted_current": int((A[:, ci] & ~R).sum()),
        })  # fmt: skip
    synth = [s for n in names if "real" not in n for s in clips[n]]
    summary = {
        "ratio_all_synthetic": choose(synth),
        "ratio_all": choose([s for n in names for s in clips[n]]),
        "current": cur,
        "held_out_mean": float(np.mean([r["held_out"] for r in rows])),
        "held_out_min": float(np.min([r["held_out"] for r in rows])),
        "current_mean": float(np.mean([r["at_current"] for r in rows])),
        "seconds": time.perf_counter() - t0,
    }
    args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    lines = [
        "# The proportion rule's leg-to-torso ratio by leave-one-clip-out",
        "",
        f"`python experiments/eval_proportions.py --frames {args.frames} --voxel-mm {args.voxel_mm:g}` "
        f"({summary['seconds']:.0f} s); see the script's docstring for the samples and their truth.",
        "",
        f"- ratio chosen on all synthetic clips **{summary['ratio_all_synthetic']:.2f}**, on all clips "
        f"{summary['ratio_all']:.2f} (was {cur:g})",
        f"- held-out balanced accuracy: mean **{summary['held_out_mean']:.3f}** (worst clip "
        f"{summary['held_out_min']:.3f}); at the old ratio {cur:g}: mean {summary['current_mean']:.3f}",
        "",
        "| held-out clip | postures | right | ratio (other clips) | held-out bal. acc. | right refused | "
        f"wrong accepted | at {cur:g}: bal. acc. | right refused | wrong accepted |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['clip']} | {r['postures']} | {r['right']} | {r['ratio']:.2f} | {r['held_out']:.3f} | "
            f"{r['right_refused']} | {r['wrong_accepted']} | {r['at_current']:.3f} | {r['right_refused_current']} | "
            f"{r['wrong_accepted_current']} |"
        )
    args.md.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
