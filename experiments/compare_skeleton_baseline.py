"""NSS skeleton curves against skeletonization baselines (issue 7, part 2).

The same synthetic volumes (capsule body; the procedural motions and every clip in
../shared/data/bvh that maps onto the body) through NSS (``nssjax.run``, default settings) and
through the baselines of ``nssjax.baselines``: 3-D thinning (scikit-image, Lee's method;
voxels -> graph, spurs under 2 voxels pruned) and TEASAR (kimimaro, when installed). Every
curve is scored by ``nssjax.evaluation.score_curve``: mean distance of the curve (by length) to
the nearest true bone, coverage of the five true limbs (fraction of each limb's length with
the curve within two voxels), the fraction of frames with all five limbs covered (coverage
>= 90% each), and seconds per frame (median; NSS's first frame of each size compiles).
Medians over frames.

    python experiments/compare_skeleton_baseline.py --voxel-mm 25 50 --every 3 --max-frames 20 \\
        --json experiments/results/skeleton_baseline.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from eval_skeleton import motions  # the same clips as experiments/eval_skeleton.py (its folder is on sys.path)

import nssjax
import nssjax.synth as S
from nssjax.baselines import skeletonize_volume, teasar_volume
from nssjax.evaluation import sample_segments, score_curve
from nssjax.synth.shapes import segment_distance
from nssjax.synth.skeleton import JOINT_PARENTS, LIMBS


def frame_ids(n: int, every: int, most: int) -> list[int]:
    ids = list(range(0, n, every))
    if len(ids) > most:  # evenly over the clip
        ids = [ids[i] for i in np.linspace(0, len(ids) - 1, most).round().astype(int)]
    return ids


def methods() -> dict:
    out = {
        "nss": lambda vol: _nss_graph(nssjax.run(vol)),
        "thinning": skeletonize_volume,
    }
    try:
        import kimimaro  # noqa: F401

        out["teasar"] = teasar_volume
    except ImportError:
        print("kimimaro is not installed: no TEASAR baseline", flush=True)
    return out


# bones by child joint; limb bones are those along the five limbs' chains, the rest is the trunk
# (pelvis-chest-neck, clavicles, hips), which lies inside the torso's capsules
_LIMB_BONES = {j for limb in LIMBS for j in limb.joints[1:]}


def split_distance(nodes, edges, frame) -> tuple[float, float]:
    """Mean distance (mm, by length) of the curve pieces nearest a limb bone, and of those nearest a trunk bone."""
    nodes, edges = np.asarray(nodes), np.asarray(edges).reshape(-1, 2)
    if len(edges) == 0:
        return float("nan"), float("nan")
    child = [j for j, p in JOINT_PARENTS.items() if p is not None]
    a = np.array([frame.joint(JOINT_PARENTS[j]) for j in child])
    b = np.array([frame.joint(j) for j in child])
    pts, w = sample_segments(nodes[edges[:, 0]], nodes[edges[:, 1]], 5.0)
    dist = segment_distance(pts, a, b)
    d, on_limb = dist.min(axis=1), np.isin(np.array(child)[dist.argmin(axis=1)], list(_LIMB_BONES))
    mean = lambda sel: float(np.average(d[sel], weights=w[sel])) if sel.any() else float("nan")  # noqa: E731
    return mean(on_limb), mean(~on_limb)


def _nss_graph(res):
    return res.skeleton.polyline()  # limbs leave their branching node through the voxel junction


def _as_graph(out):
    return out if isinstance(out, tuple) else (out.nodes, out.edges)


def evaluate(name, motion, voxel, every, most, fns) -> list[dict]:
    ids = frame_ids(motion.n_frames, every, most)
    seq = S.synthesize(motion, voxel, frames=ids)
    per = {m: [] for m in fns}
    for t, frame in zip(ids, seq.frames, strict=True):
        for m, fn in fns.items():
            t0 = time.perf_counter()
            try:
                nodes, edges = _as_graph(fn(frame.volume))
                err = None
            except nssjax.NssjaxError as exc:  # a failed frame is reported, not hidden
                nodes, edges, err = np.zeros((0, 3)), np.zeros((0, 2), int), f"{type(exc).__name__}: {exc}"
            dt = time.perf_counter() - t0
            s = score_curve(nodes, edges, frame)
            limb_d, trunk_d = split_distance(nodes, edges, frame)
            deg = np.bincount(np.asarray(edges).ravel(), minlength=len(nodes))
            per[m].append(
                {
                    "frame": t,
                    "separable": bool(frame.separable),
                    "curve_to_bone_mm": s.curve_to_bone_mm,
                    "node_to_bone_mm": s.node_to_bone_mm,
                    "longest_edge_mm": float(
                        np.linalg.norm(np.diff(np.asarray(nodes)[np.asarray(edges)], axis=1), axis=-1).max(initial=0.0)
                    ),
                    "limb_bone_mm": limb_d,
                    "trunk_bone_mm": trunk_d,
                    "coverage": list(s.coverage),
                    "limbs_covered": s.limbs_covered,
                    "ends": int(np.sum(deg == 1)),
                    "junctions": int(np.sum(deg >= 3)),
                    "seconds": dt,
                    "error": err,
                }
            )
    rows = []
    for m, fr in per.items():
        d = np.array([f["curve_to_bone_mm"] for f in fr])
        rows.append(
            {
                "motion": name,
                "voxel_mm": voxel,
                "method": m,
                "frames": len(fr),
                "separable_fraction": float(np.mean([f["separable"] for f in fr])),
                "failed_frames": int(sum(f["error"] is not None for f in fr)),
                "curve_to_bone_mm_median": float(np.nanmedian(d)),
                "node_to_bone_mm_median": float(np.nanmedian([f["node_to_bone_mm"] for f in fr])),
                "longest_edge_mm_median": float(np.median([f["longest_edge_mm"] for f in fr])),
                "limb_bone_mm_median": float(np.nanmedian([f["limb_bone_mm"] for f in fr])),
                "trunk_bone_mm_median": float(np.nanmedian([f["trunk_bone_mm"] for f in fr])),
                "coverage_by_limb_median": [
                    float(np.median([f["coverage"][k] for f in fr])) for k in range(len(LIMBS))
                ],
                "coverage_median": float(np.median([np.mean(f["coverage"]) for f in fr])),
                "limbs_covered_median": float(np.median([f["limbs_covered"] for f in fr])),
                "all_five_covered": float(np.mean([f["limbs_covered"] == 5 for f in fr])),
                "five_ends": float(np.mean([f["ends"] == 5 for f in fr])),
                "seconds_median": float(np.median([f["seconds"] for f in fr])),
                "per_frame": fr,
            }
        )
    nss = np.array([f["curve_to_bone_mm"] for f in per["nss"]])
    for r in rows:
        other = np.array([f["curve_to_bone_mm"] for f in r["per_frame"]])
        r["nss_closer_frames"] = float(np.mean(nss < other)) if r["method"] != "nss" else None
    return rows


def _fmt(rows_of_clip: list[dict], key: str, fmt: str) -> str:
    return " / ".join(format(r[key], fmt) for r in rows_of_clip)


def _pct(rows_of_clip: list[dict], key: str) -> str:
    return " / ".join(f"{100 * r[key]:.0f}%" for r in rows_of_clip)


def markdown(rows: list[dict], names: list[str]) -> str:
    clips = sorted({(r["voxel_mm"], r["motion"]) for r in rows}, key=lambda k: (k[0], _order(rows, k[1])))
    base = [m for m in names if m != "nss"]
    head = (
        f"Each cell: {' / '.join(names)}.\n\n"
        "| motion | voxel | frames | separable | curve-bone mm (median) | NSS closer than "
        + " / ".join(base)
        + " (frames) | limb coverage (median) | limbs covered (median) | all five covered | five ends "
        "| s/frame (median) |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    out = []
    for voxel, motion in clips:
        rs = [
            next(r for r in rows if r["voxel_mm"] == voxel and r["motion"] == motion and r["method"] == m)
            for m in names
        ]
        out.append(
            f"| {motion} | {voxel:g} | {rs[0]['frames']} | {100 * rs[0]['separable_fraction']:.0f}% "
            f"| {_fmt(rs, 'curve_to_bone_mm_median', '.1f')} | {_pct(rs[1:], 'nss_closer_frames')} "
            f"| {_pct(rs, 'coverage_median')} | {_fmt(rs, 'limbs_covered_median', 'g')} "
            f"| {_pct(rs, 'all_five_covered')} | {_pct(rs, 'five_ends')} | {_fmt(rs, 'seconds_median', '.3f')} |"
        )
    return head + "\n".join(out) + "\n"


def markdown_detail(rows: list[dict], names: list[str]) -> str:
    """Where the distance comes from (limb vs trunk bones), and which limbs are covered."""
    clips = sorted({(r["voxel_mm"], r["motion"]) for r in rows}, key=lambda k: (k[0], _order(rows, k[1])))
    limbs = " | ".join(f"{limb.name} coverage" for limb in LIMBS)
    head = (
        f"Each cell: {' / '.join(names)}.\n\n| motion | voxel | curve-bone mm, limb bones | curve-bone mm, trunk bones "
        f"| node-bone mm (nodes only) | longest edge mm | {limbs} |\n|---|---|---|---|---|---|"
        + "---|" * len(LIMBS)
        + "\n"
    )
    out = []
    for voxel, motion in clips:
        rs = [
            next(r for r in rows if r["voxel_mm"] == voxel and r["motion"] == motion and r["method"] == m)
            for m in names
        ]
        cov = " | ".join(" / ".join(f"{100 * r['coverage_by_limb_median'][k]:.0f}%" for r in rs) for k in range(5))
        out.append(
            f"| {motion} | {voxel:g} | {_fmt(rs, 'limb_bone_mm_median', '.1f')} "
            f"| {_fmt(rs, 'trunk_bone_mm_median', '.1f')} | {_fmt(rs, 'node_to_bone_mm_median', '.1f')} "
            f"| {_fmt(rs, 'longest_edge_mm_median', '.0f')} | {cov} |"
        )
    return head + "\n".join(out) + "\n"


def _order(rows, motion) -> int:
    return next(i for i, r in enumerate(rows) if r["motion"] == motion)


def verdict(rows: list[dict], names: list[str]) -> str:
    lines = []
    for m in names[1:]:
        worse = [
            (r["motion"], r["voxel_mm"])
            for r in rows
            if r["method"] == m
            and next(
                n["curve_to_bone_mm_median"]
                for n in rows
                if n["method"] == "nss" and n["motion"] == r["motion"] and n["voxel_mm"] == r["voxel_mm"]
            )
            >= r["curve_to_bone_mm_median"]
        ]
        n_clips = sum(r["method"] == m for r in rows)
        if worse:
            where = ", ".join(f"{c} at {v:g} mm" for c, v in worse)
            lines.append(
                f"- NSS vs {m}: closer (median curve-bone distance) on {n_clips - len(worse)} of {n_clips} "
                f"clip x voxel cases; not on {where}."
            )
        else:
            lines.append(f"- NSS vs {m}: closer on every one of the {n_clips} clip x voxel cases.")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--voxel-mm", type=float, nargs="+", default=[25.0, 50.0])
    ap.add_argument("--every", type=int, default=3, help="use every k-th frame of each motion")
    ap.add_argument("--max-frames", type=int, default=20, help="at most this many frames per clip, evenly spread")
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--motions", nargs="*", default=None, help="only these motions (names)")
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    fns = methods()
    names = list(fns)
    rows = []
    t0 = time.perf_counter()
    for voxel in args.voxel_mm:
        for name, motion in motions(args.fps):
            if args.motions and name not in args.motions:
                continue
            rows += evaluate(name, motion, voxel, args.every, args.max_frames, fns)
            print(markdown(rows[-len(names) :], names).splitlines()[-1], flush=True)
    meta = {
        "command": "python experiments/compare_skeleton_baseline.py "
        + " ".join(
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items()
            if v is not None
        ),
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
        "jax": __import__("jax").__version__,
        "skimage": __import__("skimage").__version__,
        "kimimaro": _version("kimimaro"),
        "methods": names,
        "wall_seconds": time.perf_counter() - t0,
    }
    args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    args.json.with_suffix(".md").write_text(
        "# NSS skeleton curves vs skeletonization baselines\n\n"
        f"`{meta['command']}` ({meta['machine']}, jax {meta['jax']}, scikit-image {meta['skimage']}, "
        f"kimimaro {meta['kimimaro']}, {meta['wall_seconds']:.0f} s)\n\n"
        "Methods: **nss** = `nssjax.run` (default settings); **thinning** = `nssjax.baselines.skeletonize_volume` "
        "(scikit-image Lee thinning, 26-connected voxel graph, spurs < 2 voxels pruned); **teasar** = "
        "`nssjax.baselines.teasar_volume` (kimimaro, scale 1.5, const 4 voxels). Scored by "
        "`nssjax.evaluation.score_curve`: curve-bone = mean distance (by length) of the curve to the nearest "
        "true bone; a limb is covered where the curve passes within 2 voxels, and counts as covered at >= 90% "
        "of its length; five ends = the graph has exactly five ends. Medians over frames; seconds per frame "
        "include NSS's compilation on the first frame of each size.\n\n"
        + markdown(rows, names)
        + "\n"
        + verdict(rows, names)
        + "\n## Where the distance comes from, and which limbs are covered (medians over frames)\n\n"
        "Curve pieces are split by their nearest true bone: limb bones (the five limbs' chains) or trunk bones "
        "(pelvis-chest-neck, clavicles, hips, which lie inside the torso). Node-bone: the mean over the graph's nodes "
        "alone (`score_skeleton`'s curve_to_bone_mm for NSS), which ignores what the edges between them cut through; "
        "longest edge: the graph's longest straight segment.\n\n" + markdown_detail(rows, names)
    )


def _version(mod: str) -> str:
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:  # noqa: BLE001 - not installed
        return "not installed"


if __name__ == "__main__":
    main()
