"""Tracking error of the simulated MuJoCo humanoid (issue 9's experiment).

Per motion and variant (fixed-base upper body, floating full body): the RMS and largest
rotation error per joint (degrees, simulated vs target rotation relative to the parent),
whether the run stayed stable, whether the floating body stayed upright, the body mass and
the seconds per simulated second. Motions: the procedural waving on the canonical skeleton
(exact joint rotations), the motion nssjax recovers from its synthetic volumes (when the
sequence pass is available), and the real clips in ../shared/data/bvh (first --seconds).

    python experiments/sim_tracking.py --seconds 6 --out experiments/results/sim_tracking.md
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

import nssjax.synth as S
from nssjax.sim import joint_motion_bvh, simulate

ROOT = Path(__file__).resolve().parent.parent
BVH_DIR = ROOT.parent / "shared" / "data" / "bvh"


def sources(with_recovered: bool):
    yield "waving (synthetic, 6 s at 10 Hz)", joint_motion_bvh(S.waving(n_frames=61, fps=10.0))
    if with_recovered:
        import nssjax

        seq = S.synthesize(S.waving(n_frames=20), 50.0)
        yield "waving recovered by nssjax (20 frames, 50 mm)", nssjax.run_sequence(
            [f.volume for f in seq.frames], fps=seq.fps
        )
    for path in sorted(BVH_DIR.glob("*.bvh")):
        yield path.name, path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="simulate each clip's first seconds")
    ap.add_argument("--no-recovered", action="store_true", help="skip the motion recovered from volumes")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "sim_tracking.md")
    args = ap.parse_args()
    rows, joints_seen = [], []
    for name, src in sources(not args.no_recovered):
        for upper in (True, False):
            t0 = time.perf_counter()
            res = simulate(src, upper_body=upper, max_seconds=args.seconds)
            wall = time.perf_counter() - t0
            rms = res.rms_deg
            peak = {n: float(res.joint_error_deg[:, k].max()) for k, n in enumerate(res.joint_names)}
            for n in rms:
                if n not in joints_seen:
                    joints_seen.append(n)
            rows.append((name, upper, res, rms, peak, wall))
            print(name, "upper" if upper else "full", {k: round(v, 1) for k, v in rms.items()}, res.stable, res.upright)
    lines = [
        "# Simulated humanoid tracking (MuJoCo)",
        "",
        f"`python experiments/sim_tracking.py --seconds {args.seconds:g}`; MuJoCo {mujoco.__version__}, "
        f"{platform.processor() or platform.machine()}, 2 ms steps, PD 20 Hz / damping ratio 1 with velocity "
        "feed-forward, 1050 kg/m^3 capsules. Upper body: fixed base with gravity compensation. Full body: "
        "floating root, no balance controller. Per joint: RMS / largest rotation error in degrees "
        "(simulated vs target rotation relative to the parent segment).",
        "",
        "| motion | model | kg | stable | upright (max tilt) | "
        + " | ".join(joints_seen) + " | s per sim s |",
        "|" + "---|" * (6 + len(joints_seen)),
    ]
    for name, upper, res, rms, peak, wall in rows:
        cells = [f"{rms[n]:.1f} / {peak[n]:.0f}" if n in rms else "" for n in joints_seen]
        up = "" if res.upright is None else f"{'yes' if res.upright else 'no'} ({res.max_tilt_deg:.0f}°)"
        stable = "yes" if res.stable else f"no, at {res.unstable_at:.2f} s"
        lines.append(
            f"| {name} | {'upper, fixed' if upper else 'full, floating'} | {sum(res.masses.values()):.0f} | {stable} "
            f"| {up} | " + " | ".join(cells) + f" | {wall / max(res.times[-1], 1e-9):.2f} |"
        )
    lines += [
        "",
        "Notes: joint names follow the segments (`l_arm_upper` is the shoulder joint, `l_arm_lower` the",
        "elbow, `torso` the waist; the nssjax BVH has one rigid torso, so no waist joint). Without a",
        "balance controller the floating body is not expected to stay upright on its capsule feet; its",
        "tracking errors include the fall.",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    np.set_printoptions(precision=2)
    main()
