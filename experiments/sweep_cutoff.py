"""The sequence pass's low-pass cutoff against ground truth: one unfiltered run per clip, then
the zero-phase Butterworth filter of ``run_sequence`` (step 5, joint rotations and root) at each
``--cutoffs`` value, scored as ``eval_accuracy.py`` scores (``nssjax.evaluation.score_motion``).

Filtering is the last step before forward kinematics, so filtering an unfiltered motion's
rotations and root afterwards is exactly ``run_sequence`` with that ``cutoff_hz`` (0: none),
and one sequence pass per clip serves every cutoff. The clips and volumes are
``eval_accuracy.py``'s (same options):

    python experiments/sweep_cutoff.py --bvh ../shared/data/bvh/*.bvh --motions waving walking jumping_jacks \\
        --fps 10 --voxel-mm 25 --body capsules --cameras 0 --max-frames 30 --cutoffs 0 2 2.5 3 3.5 4 4.5 \\
        --json experiments/results/cutoff_capsules_25mm_direct.json
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import eval_accuracy as E  # noqa: E402

import nssjax  # noqa: E402
from nssjax.evaluation import TARGET_JOINTS, score_motion  # noqa: E402
from nssjax.io.atomic import atomic_open  # noqa: E402
from nssjax.kinematics.model import JOINT_NAMES, forward_kinematics, globals_from_locals, joint_positions  # noqa: E402
from nssjax.sequence.filtering import lowpass, lowpass_rotations  # noqa: E402

TC = [JOINT_NAMES.index(j) for j in TARGET_JOINTS]


def filtered_joints(motion, fps: float, cutoff: float, order: int) -> np.ndarray:
    """Joints (T, J, 3) of an unfiltered ``Motion`` low-pass filtered as ``run_sequence`` does."""
    L, root = np.array(motion.local_rotations), np.array(motion.root_positions)
    if cutoff > 0:
        L = lowpass_rotations(L, fps, cutoff=cutoff, order=order)
        root = lowpass(root, fps, cutoff=cutoff, order=order)
    G = np.asarray(globals_from_locals(L, motion.model.parents))
    return np.asarray(joint_positions(np.asarray(forward_kinematics(motion.model, root, G))))


def main(argv=None) -> int:
    ap = E.parser()
    ap.description = __doc__.split("\n\n")[0]
    ap.add_argument("--cutoffs", nargs="+", type=float, default=[0, 2, 2.5, 3, 3.5, 4, 4.5], help="Hz; 0: unfiltered")
    ap.add_argument("--order", type=int, default=nssjax.SequenceConfig().order)
    a = ap.parse_args(argv)
    if a.json is None:
        ap.error("--json is required")
    mh = None
    if a.body == "makehuman":
        from nssjax.synth.makehuman import load_makehuman

        mh = load_makehuman(a.makehuman)
    fps = a.fps / a.every
    rows, t0 = [], time.perf_counter()
    for name, motion, skip in E.clips(a):
        if motion is None:
            print(f"{name}: skipped ({skip})", flush=True)
            continue
        seq, sources = E.synthesize(motion, a.body, a.voxel_mm, None, mh)
        vols = seq.volumes if a.cameras == 0 else E.carved_volumes(seq, sources, a.cameras, a.voxel_mm, None)
        out = nssjax.run_sequence(
            vols, fps=fps, config=nssjax.Config(sequence=nssjax.SequenceConfig(cutoff_hz=0, order=a.order))
        )
        row = {"bvh": name, "frames": len(vols), "cutoffs": {}}
        for c in a.cutoffs:
            s = score_motion(filtered_joints(out, fps, c, a.order), seq.joints)
            row["cutoffs"][f"{c:g}"] = {
                "mpjpe_mm": float(np.nanmean(s.joint_error_mm[:, TC])),
                "bone_dir_err_deg_median": float(s.bone_dir_median_deg()),
                "jitter_ratio": float(s.jitter_ratio),
            }
        rows.append(row)
        print(name, " ".join(f"{k}: {v['mpjpe_mm']:.1f}" for k, v in row["cutoffs"].items()), flush=True)
    if not rows:
        raise SystemExit("no clip could be run")
    n = sum(r["frames"] for r in rows)
    summary = {
        f"{c:g}": {
            "mpjpe_mm": sum(r["cutoffs"][f"{c:g}"]["mpjpe_mm"] * r["frames"] for r in rows) / n,
            "jitter_ratio_median": float(np.median([r["cutoffs"][f"{c:g}"]["jitter_ratio"] for r in rows])),
        }
        for c in a.cutoffs
    }
    cmd = "python experiments/sweep_cutoff.py " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"command": cmd, "machine": f"{platform.machine()}, jax {__import__('jax').__version__}",
            "seconds": time.perf_counter() - t0}  # fmt: skip
    with atomic_open(a.json) as f:
        f.write(json.dumps({"meta": meta, "clips": rows, "summary": summary}, indent=1) + "\n")
    cuts = [f"{c:g}" for c in a.cutoffs]
    lines = [
        f"# Low-pass cutoff sweep: {a.body}, {a.voxel_mm:g} mm, "
        f"{'direct' if a.cameras == 0 else f'{a.cameras} cameras'}, {fps:g} Hz",
        "",
        f"`{cmd}` ({meta['machine']}, {meta['seconds']:.0f} s). MPJPE target (mm) / jitter ratio per",
        f"cutoff (Hz; 0 = unfiltered), order {a.order} forwards and backwards; the last row frame-weighted",
        "(jitter: median over clips).",
        "",
        "| clip | " + " | ".join(f"{c} Hz" for c in cuts) + " |",
        "|---|" + "---|" * len(cuts),
    ]
    for r in rows:
        cells = [f"{r['cutoffs'][c]['mpjpe_mm']:.1f} / {r['cutoffs'][c]['jitter_ratio']:.2f}" for c in cuts]
        lines.append(f"| {r['bvh']} | " + " | ".join(cells) + " |")
    lines.append(
        "| **all** | "
        + " | ".join(f"**{summary[c]['mpjpe_mm']:.2f}** / {summary[c]['jitter_ratio_median']:.2f}" for c in cuts)
        + " |"
    )
    with atomic_open(a.json.with_suffix(".md")) as f:
        f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
