"""Many sequences at once (issue 24): ``nssjax batch`` with one worker against two pinned workers, and a
cold against a warm compilation cache.

    python experiments/bench_batch.py --repeats 2
    # writes experiments/results/batch_cpu.{json,md}

- Data: 8 synthetic sequences of 20 frames at 50 mm (the procedural waving, walking and jumping jacks on
  bodies of 1.55-1.90 m), written as sequence files into a temporary folder.
- Cold / warm: ``python -m nssjax run SEQ -o out.bvh`` on one of them (the walk) in a new process, twice,
  with ``NSSJAX_CACHE_DIR`` a new empty folder (cold: every kernel compiled and written) and then the same
  folder (warm: every kernel read back); wall time of the whole process (imports included), per repeat
  with a fresh folder. The same for the walk with the synthetic capture's artifacts, whose frames without
  a posture are fitted (the fit's compilation, ~20 s alone, is in its cold run).
- Throughput: ``nssjax.batch.run_many`` on the 8 sequences with a LocalCluster of ``jobs`` = 1 and 2
  spawned single-threaded workers pinned one per core (the cluster ``nssjax batch`` starts; its start,
  the workers importing nssjax, timed apart), on a compilation cache warmed by one untimed batch first,
  the two settings alternated; sequences per hour = 8 / (start + run) * 3600. The workers' CPU
  affinity is read back from them to show the pinning.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
N_SEQUENCES = 8
N_FRAMES = 20
VOXEL_MM = 50.0


def make_sequences(folder: Path, n_sequences: int = N_SEQUENCES, n_frames: int = N_FRAMES) -> list[Path]:
    import nssjax.synth as S
    from nssjax.io import save_sequence

    makers = [S.waving, S.walking, S.jumping_jacks]
    heights = [1550.0, 1650.0, 1750.0, 1800.0, 1900.0, 1700.0, 1600.0, 1850.0]
    out = []
    for i in range(n_sequences):
        make = makers[i % len(makers)]
        motion = make(n_frames=n_frames, prop=S.Proportions(height_mm=heights[i % len(heights)]))
        seq = S.synthesize(motion, VOXEL_MM)
        out.append(save_sequence(folder / f"seq{i}_{make.__name__}.npz", seq.volumes, fps=seq.fps))
    return out


def make_artifact_sequence(folder: Path, n_frames: int = N_FRAMES) -> Path:
    """The walk with the synthetic capture's artifacts (ghost and shadow voxels, dropout): frames
    without a posture of their own, so the run also fits the model into them (and compiles the fit)."""
    import nssjax.synth as S
    from nssjax.io import save_sequence

    seq = S.synthesize(S.walking(n_frames=n_frames), VOXEL_MM, artifacts=S.ArtifactModel(), seed=1)
    return save_sequence(folder / "walking_artifacts.npz", seq.volumes, fps=seq.fps)


def cli_run(seq: Path, out: Path, cache: Path) -> tuple[float, str]:
    """Wall seconds of ``python -m nssjax run SEQ -o OUT.bvh --quiet`` in a new process, and the motion's
    summary it prints (``SEQ: T frames at F Hz: n measured, m fitted, ...``)."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "NSSJAX_CACHE")}
    env["NSSJAX_CACHE_DIR"] = str(cache)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "nssjax", "run", str(seq), "-o", str(out), "--quiet"], env=env,
                       capture_output=True, text=True)  # fmt: skip
    seconds = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"nssjax run failed: {r.stderr[-2000:]}")
    summary = next((ln[len(str(seq)) + 2 :] for ln in r.stdout.splitlines() if ln.startswith(f"{seq}: ")), "")
    return seconds, summary


def cold_warm(seq: Path, work: Path, repeats: int, label: str) -> list[dict]:
    """``repeats`` pairs of a cold run (a new empty cache folder) and a warm one (the same folder)."""
    rows = []
    for k in range(repeats):
        cache = work / f"cache_{label}{k}"
        cold_bvh, warm_bvh = work / f"{label}{k}_cold" / "m.bvh", work / f"{label}{k}_warm" / "m.bvh"
        cold_bvh.parent.mkdir()
        warm_bvh.parent.mkdir()
        cold, summary = cli_run(seq, cold_bvh, cache)
        entries = sum(1 for p in cache.iterdir() if p.name.endswith("-cache"))
        warm, _ = cli_run(seq, warm_bvh, cache)
        rows.append({
            "sequence": label, "repeat": k, "cold_s": cold, "warm_s": warm, "cache_entries": entries,
            "same_bvh": cold_bvh.read_bytes() == warm_bvh.read_bytes(), "summary": summary,
        })  # fmt: skip
        print(f"{label}: cold {cold:.1f} s, warm {warm:.1f} s ({entries} kernels cached), {summary}", flush=True)
    return rows


def _affinity() -> list[int]:
    return sorted(os.sched_getaffinity(0))


def batch_run(seqs: list[Path], out: Path, jobs: int) -> dict:
    from nssjax.batch import _local_client, run_many

    t = time.perf_counter()
    client, cluster = _local_client(jobs)
    try:
        client.wait_for_workers(jobs)
        start = time.perf_counter() - t
        affinity = sorted(map(tuple, client.run(_affinity).values()))
        t = time.perf_counter()
        result = run_many(seqs, out, client=client)
        run = time.perf_counter() - t
    finally:
        client.close()
        cluster.close()
    assert result.ok and all(r.status == "ok" for r in result.items), result.table()
    return {
        "jobs": jobs, "start_s": start, "run_s": run, "total_s": start + run,
        "item_s": [r.seconds for r in result.items], "affinity": [list(a) for a in affinity],
        "sequences_per_hour": len(seqs) / (start + run) * 3600.0,
        "frames_measured": sum(r.measured for r in result.items), "frames": sum(r.frames for r in result.items),
    }  # fmt: skip


def throughput(seqs: list[Path], work: Path, repeats: int) -> tuple[dict, list[dict]]:
    os.environ["NSSJAX_CACHE_DIR"] = str(work / "cache_batch")  # the spawned workers inherit it
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
    t = time.perf_counter()
    warmup = batch_run(seqs, work / "warmup", 2)
    warmup["wall_s"] = time.perf_counter() - t
    print(f"warm-up batch (compiles into the cache): {warmup['total_s']:.1f} s", flush=True)
    rows = []
    for k in range(repeats):
        for jobs in (1, 2):
            row = batch_run(seqs, work / f"out_{jobs}_{k}", jobs)
            row["repeat"] = k
            rows.append(row)
            print(f"jobs={jobs}: start {row['start_s']:.1f} s + run {row['run_s']:.1f} s, "
                  f"{row['sequences_per_hour']:.0f} sequences/h, affinity {row['affinity']}", flush=True)  # fmt: skip
    return warmup, rows


def _each(rows: list[dict], key: str) -> str:
    return ", ".join(f"{r[key]:.1f}" for r in rows)


def markdown(meta: dict, coldwarm: list[dict], warmup: dict, rows: list[dict]) -> str:
    med = statistics.median
    lines = [
        "# Many sequences at once: one worker against two pinned workers; cold against warm compilation cache",
        "",
        f"Machine: {meta['machine']}, load average {meta['load_before']} before, {meta['load_after']} after "
        f"(this run's own load included; other jobs on a shared machine show as more than its cores). "
        f"{meta['when']}. Command: `{meta['command']}`. Sequences of {meta['frames']} frames at {VOXEL_MM:g} mm.",
        "",
        "## Cold and warm compilation cache: `nssjax run` of one sequence, a new process each",
        "",
        "| sequence | frames (fill) | run | wall s (median) | each repeat |",
        "|---|---|---|---|---|",
    ]
    labels = list(dict.fromkeys(r["sequence"] for r in coldwarm))
    what = {"clean": "the walk", "artifacts": "the walk with capture artifacts"}
    for label in labels:
        rs = [r for r in coldwarm if r["sequence"] == label]
        fill = rs[0]["summary"].split(" Hz: ")[-1].split(", arm1")[0].split(", sides")[0]
        lines += [
            f"| {what[label]} | {fill} | cold (empty cache) | {med(r['cold_s'] for r in rs):.1f} | "
            f"{_each(rs, 'cold_s')} |",
            f"| | | warm (the cold run's cache) | {med(r['warm_s'] for r in rs):.1f} | {_each(rs, 'warm_s')} |",
        ]
    lines.append("")
    for label in labels:
        rs = [r for r in coldwarm if r["sequence"] == label]
        lines.append(
            f"- {what[label]}: cold / warm **{med(r['cold_s'] / r['warm_s'] for r in rs):.1f}x** (median of the "
            f"repeats' ratios; target >= 3x); kernels cached {', '.join(str(r['cache_entries']) for r in rs)}; "
            f"the warm BVH equals the cold one byte for byte: {all(r['same_bvh'] for r in rs)}."
        )
    lines += [
        "",
        "Both runs are whole processes (`python -m nssjax run`), so importing JAX and nssjax (3-7 s on this "
        "machine) is in both; the cache removes XLA's compilation, not JAX's tracing.",
        "",
        f"## Throughput: `run_many` on {meta['sequences']} sequences, warm cache",
        "",
        "| workers | cluster start s | run s | total s | sequences / hour | worker CPUs | repeats |",
        "|---|---|---|---|---|---|---|",
    ]
    by = {j: [r for r in rows if r["jobs"] == j] for j in (1, 2)}
    for j, rs in by.items():
        lines.append(
            f"| {j} | {med(r['start_s'] for r in rs):.1f} | {med(r['run_s'] for r in rs):.1f} | "
            f"{med(r['total_s'] for r in rs):.1f} | {med(r['sequences_per_hour'] for r in rs):.0f} | "
            f"{rs[0]['affinity']} | {len(rs)} |"
        )
    sp_total = med(r["total_s"] for r in by[1]) / med(r["total_s"] for r in by[2])
    sp_run = med(r["run_s"] for r in by[1]) / med(r["run_s"] for r in by[2])
    lines += [
        "",
        f"Two pinned workers against one: **{sp_total:.2f}x** the throughput counting the cluster's start "
        f"(spawning the workers, each importing nssjax), {sp_run:.2f}x the tasks alone (target >= 1.8x). "
        f"Each worker process also traces every kernel once (the cache holds XLA's output, not the traces). "
        f"The untimed warm-up batch (2 workers, compiling into the cache) took {warmup['total_s']:.1f} s. "
        f"Frames with their own posture: {rows[0]['frames_measured']} of {rows[0]['frames']} per batch.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=2, help="cold / warm pairs of the walk, and batches per setting")
    p.add_argument("--artifact-repeats", type=int, default=1, help="cold / warm pairs of the artifacts walk")
    p.add_argument("--sequences", type=int, default=N_SEQUENCES, help="(a smaller run to try the script)")
    p.add_argument("--frames", type=int, default=N_FRAMES, help="frames per sequence")
    p.add_argument("--json", type=Path, default=HERE / "results" / "batch_cpu.json")
    a = p.parse_args(argv)
    meta = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": "python experiments/bench_batch.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "repeats": a.repeats, "sequences": a.sequences, "frames": a.frames,
        "load_before": " ".join(f"{x:.1f}" for x in os.getloadavg()),
    }  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="nssjax-bench-batch-") as tmp:
        work = Path(tmp)
        seqs = make_sequences(work, a.sequences, a.frames)
        coldwarm = cold_warm(seqs[1], work, a.repeats, "clean")
        if a.artifact_repeats:
            coldwarm += cold_warm(make_artifact_sequence(work, a.frames), work, a.artifact_repeats, "artifacts")
        warmup, rows = throughput(seqs, work, a.repeats)
    meta["load_after"] = " ".join(f"{x:.1f}" for x in os.getloadavg())
    from nssjax.io.atomic import atomic_open

    a.json.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(a.json, "w") as f:
        f.write(json.dumps({"meta": meta, "cold_warm": coldwarm, "warmup": warmup, "throughput": rows}, indent=1))
    with atomic_open(a.json.with_suffix(".md"), "w") as f:
        f.write(markdown(meta, coldwarm, warmup, rows))
    print(a.json.with_suffix(".md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
