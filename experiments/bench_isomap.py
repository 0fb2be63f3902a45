"""Isomap benchmark: nssjax (exact, landmarks) against scikit-learn and SciPy on the demo body.

    python experiments/bench_isomap.py --voxel-mm 50 30 25 20 --json OUT.json

Writes a list of rows ``{method, voxel_mm, n_points, seconds, compile_seconds, peak_mb, ...}``
(methods: nssjax_exact, nssjax_landmark_128, nssjax_landmark_256, sklearn_isomap,
scipy_dijkstra_all, scipy_dijkstra_landmark_256) and a markdown table beside it (``.md``).

- Body: ``nssjax.synth.demo_volume(voxel_mm)``, 26-neighbour voxel graph (radius sqrt(3) x voxel
  for scikit-learn, path_method auto, 3 components).
- Each method runs in its own subprocess (so peak memory is its own): ``seconds`` is the
  median of ``--repeats`` steady-state runs, ``compile_seconds`` the first run's excess over
  that median (JAX compilation; 0 for the peers), ``peak_mb`` the growth of the process's
  peak RSS (``ru_maxrss``) over its RSS after imports and building the volume, i.e. what the
  method itself needed at its worst; ``process_peak_mb`` is the whole process's.
- nssjax rows time the whole ``nssjax.isomap`` (graph + geodesics + MDS + residual variance);
  SciPy rows time only the shortest paths on a prebuilt graph; scikit-learn rows time
  ``Isomap.fit_transform`` from points.
- ``gminplus_per_s``: (min,+) pairs evaluated by the geodesic kernel / geodesic seconds
  (``geodesic_method`` says which kernel ``method="auto"`` chose).
- ``steady_peak_mb``: RSS sampled every 2 ms during the steady-state runs, over the RSS just
  before them (what a frame costs once the kernels are compiled; results of earlier runs of
  the same process that are still referenced count in the baseline).
- ``--merge``: replace only the rows of this invocation's (method, voxel) pairs in an
  existing JSON (and its ``_kernels.json``), keep the others, and rewrite the markdown from all
  rows.
- The nssjax workers run with ``XLA_FLAGS=--xla_cpu_prefer_vector_width=512`` unless
  ``--no-vector-flag`` (the library never sets it; it is the caller's environment).
- Peers that would take minutes are skipped above ``--all-pairs-max-n`` points (the row says
  so) instead of being run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

METHODS = [
    "nssjax_exact",
    "nssjax_landmark_128",
    "nssjax_landmark_256",
    "sklearn_isomap",
    "scipy_dijkstra_all",
    "scipy_dijkstra_landmark_256",
]
ALL_PAIRS = {"nssjax_exact", "sklearn_isomap", "scipy_dijkstra_all"}
KERNELS = ["kernel_gauss_seidel", "kernel_relax", "kernel_floyd_warshall"]
VECTOR_FLAG = "--xla_cpu_prefer_vector_width=512"


def _write(path: Path, text: str) -> None:
    from nssjax.io.atomic import atomic_open

    with atomic_open(path) as f:  # a killed run never leaves a half-written table
        f.write(text)


def _rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _current_rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _RssSampler:
    """Largest RSS seen (every 2 ms) while active: the steady-state peak, without the one-time
    compilation that ``ru_maxrss`` also counts."""

    def __init__(self):
        import threading

        self.peak, self._on = 0.0, False
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while self._on:
            self.peak = max(self.peak, _current_rss_mb())
            time.sleep(0.002)

    def __enter__(self):
        self._on = True
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._on = False
        self._t.join()
        self.peak = max(self.peak, _current_rss_mb())


STEADY: dict = {}


def _timed(fn, repeats: int, warmup: bool = True):
    first = None
    if warmup:
        t = time.perf_counter()
        fn()
        first = time.perf_counter() - t
    times, outs = [], []
    base = _current_rss_mb()
    with _RssSampler() as rss:
        for _ in range(repeats):
            t = time.perf_counter()
            o = fn()
            times.append(time.perf_counter() - t)
            outs.append(o)
    STEADY["steady_peak_mb"] = max(rss.peak - base, 0.0)
    return first, times, outs


def worker(method: str, voxel_mm: float, repeats: int) -> dict:
    import numpy as np

    from nssjax.manifold import maxmin_landmarks, volume_graph
    from nssjax.synth import demo_volume

    vol = demo_volume(voxel_mm)
    n = vol.n_occupied
    row: dict = {"method": method, "voxel_mm": voxel_mm, "n_points": n}
    extra: dict = {}
    if method.startswith("nssjax") or method.startswith("kernel"):
        import jax

        import nssjax
        from nssjax.manifold import geodesic

        jax.block_until_ready(jax.numpy.zeros(1) + 1)
    base = _current_rss_mb()

    if method.startswith("nssjax"):
        L = None if method == "nssjax_exact" else int(method.rsplit("_", 1)[1])

        def fn():
            return nssjax.isomap(vol, landmarks=L)

        first, times, outs = _timed(fn, repeats)
        geo = [o.timings["geodesics"] for o in outs]
        info = outs[-1].info
        extra = {
            "geodesic_seconds": statistics.median(geo),
            "mds_seconds": statistics.median([o.timings["mds"] for o in outs]),
            "geodesic_method": info.get("method"),
            "sweeps": info["sweeps"],
            "gminplus_per_s": info["minplus_ops"] / statistics.median(geo) / 1e9,
            "residual_variance": outs[-1].residual_variance,
            "mds_iterations": info.get("mds_iterations"),
        }
    elif method.startswith("kernel"):
        g = volume_graph(vol)
        kernel = method.removeprefix("kernel_")

        def fn():
            D, info = geodesic._padded_all_pairs(g, kernel, "float32")
            return jax.block_until_ready(D), info

        first, times, outs = _timed(fn, repeats)
        info = outs[-1][1]
        extra = {k: v for k, v in info.items() if k != "method"}
        if "minplus_ops" in info:
            extra["gminplus_per_s"] = info["minplus_ops"] / statistics.median(times) / 1e9
    elif method == "sklearn_isomap":
        from sklearn.manifold import Isomap

        pts = vol.points()
        r = float(vol.voxel_size[0]) * np.sqrt(3) * (1 + 1e-9)

        def fn():
            return Isomap(n_neighbors=None, radius=r, n_components=3).fit_transform(pts)

        first, times, _ = _timed(fn, repeats, warmup=False)  # nothing to compile
        first = statistics.median(times)
    elif method.startswith("scipy"):
        from scipy.sparse.csgraph import dijkstra, shortest_path

        g = volume_graph(vol)
        A = g.to_scipy()
        if method == "scipy_dijkstra_all":

            def fn():
                return shortest_path(A, method="D", directed=False)
        else:
            lm = maxmin_landmarks(g.points, 256)

            def fn():
                return dijkstra(A, directed=False, indices=lm)

        first, times, _ = _timed(fn, repeats, warmup=False)
        first = statistics.median(times)
    else:
        raise SystemExit(f"unknown method {method}")
    med = statistics.median(times)
    row.update(
        seconds=med,
        compile_seconds=max(first - med, 0.0),
        peak_mb=max(_rss_mb() - base, 0.0),
        process_peak_mb=_rss_mb(),
        steady_peak_mb=STEADY.get("steady_peak_mb"),
        runs=times,
        **extra,
    )
    return row


def run_one(method, voxel_mm, repeats, vector_flag, timeout) -> dict:
    env = dict(os.environ)
    if vector_flag:
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + VECTOR_FLAG).strip()
    cmd = [sys.executable, __file__, "--worker", method, str(voxel_mm), "--repeats", str(repeats)]
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"method": method, "voxel_mm": voxel_mm, "skipped": f"over {timeout} s timeout"}
    if p.returncode != 0:
        return {"method": method, "voxel_mm": voxel_mm, "error": p.stderr[-2000:]}
    row = json.loads(p.stdout.strip().splitlines()[-1])
    row["xla_flags"] = env.get("XLA_FLAGS", "") if method.startswith(("nssjax", "kernel")) else ""
    return row


def _fmt(row) -> str:
    if row is None:
        return "—"
    if "skipped" in row:
        return "skipped"
    if "error" in row:
        return "error"
    steady = row.get("steady_peak_mb")
    mem = f"{row['peak_mb']:.0f} MB" + (f", steady {steady:.0f}" if steady is not None else "")
    return f"{row['seconds']:.3g} s ({mem})"


def _ratio(a, b) -> str:
    if not a or not b or "seconds" not in a or "seconds" not in b:
        return "—"
    return f"{a['seconds'] / b['seconds']:.1f}x"


def markdown(rows, kernel_rows, meta) -> str:
    by = {(r["method"], r["voxel_mm"]): r for r in rows}
    sizes = sorted({r["voxel_mm"] for r in rows}, reverse=True)
    out = [
        "# Isomap on the demo body: nssjax vs scikit-learn and SciPy (CPU)",
        "",
        f"Machine: {meta['machine']}. {meta['when']}. Command: `{meta['command']}`.",
        "Median of steady-state runs; compile time apart; peak MB = growth of the process's",
        "peak RSS over its RSS after imports (each method in its own process; for nssjax it",
        "includes compiling), steady = RSS peak during the steady runs only. nssjax times the",
        "whole `isomap()` (graph + geodesics + MDS + residual variance), float32; SciPy times",
        "only the shortest paths on a prebuilt graph. Shared, noisy machine (2 cores, other jobs",
        "running): compare within a row.",
        "Exact geodesics: "
        + ", ".join(sorted({f"`{r['geodesic_method']}`" for r in rows
                            if r.get("method") == "nssjax_exact" and r.get("geodesic_method")}) or {"`relax`"})
        + " (`method=\"auto\"`); exact sweeps: the most sweeps (for `gauss_seidel`: passes,",
        "forward or backward) any chunk of sources needed; G(min,+)/s: the (min,+) pairs its",
        "kernel evaluated / geodesic seconds. Landmark geodesics: "
        + ", ".join(sorted({f"`{r['geodesic_method']}`" for r in rows
                            if r.get("method", "").startswith("nssjax_landmark") and r.get("geodesic_method")})
                    or {"`relax_landmarks`"})
        + ".",
        "",
        "| voxel | N | " + " | ".join(METHODS) + " |",
        "|---|---|" + "---|" * len(METHODS),
    ]
    for v in sizes:
        n = next(r["n_points"] for r in rows if r["voxel_mm"] == v and "n_points" in r)
        cells = [_fmt(by.get((m, v))) for m in METHODS]
        out.append(f"| {v:g} mm | {n:,} | " + " | ".join(cells) + " |")
    out += [
        "",
        "Ratios (peer seconds / nssjax seconds, same run) and kernel throughput:",
        "",
        "| voxel | sklearn / exact | SciPy all / exact | sklearn / landmark-256 | "
        "SciPy landmark-256 / landmark-256 | exact compile s | exact sweeps | exact G(min,+)/s "
        "| landmark-256 G(min,+)/s | residual variance exact / lm-256 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in sizes:
        ex, l2 = by.get(("nssjax_exact", v)), by.get(("nssjax_landmark_256", v))
        sk, sa = by.get(("sklearn_isomap", v)), by.get(("scipy_dijkstra_all", v))
        sl = by.get(("scipy_dijkstra_landmark_256", v))

        def g(r, key, fmt="{:.1f}"):
            return fmt.format(r[key]) if r and key in r and r[key] is not None else "—"

        rv = f"{g(ex, 'residual_variance', '{:.4f}')} / {g(l2, 'residual_variance', '{:.4f}')}"
        out.append(
            f"| {v:g} mm | {_ratio(sk, ex)} | {_ratio(sa, ex)} | {_ratio(sk, l2)} | "
            f"{_ratio(sl, l2)} | {g(ex, 'compile_seconds', '{:.2f}')} | {g(ex, 'sweeps', '{}')} "
            f"| {g(ex, 'gminplus_per_s')} | {g(l2, 'gminplus_per_s')} | {rv} |"
        )
    runs = sorted({r.get("measured", "an earlier run") for r in rows if "seconds" in r})
    if len(runs) > 1:
        out += ["", "Rows come from several runs (`--merge`); each run's rows, every ratio within a row:"]
        for when in runs:
            cells = sorted({(r["voxel_mm"], r["method"]) for r in rows
                            if "seconds" in r and r.get("measured", "an earlier run") == when})
            sizes_ = sorted({c[0] for c in cells}, reverse=True)
            out.append(f"- {when}: " + "; ".join(
                f"{v:g} mm: " + ", ".join(m for vv, m in cells if vv == v) for v in sizes_))
    skipped = [r for r in rows if "skipped" in r or "error" in r]
    if skipped:
        out += ["", "Not run:"]
        out += [
            f"- {r['method']} at {r['voxel_mm']:g} mm: {r.get('skipped') or 'error'}"
            for r in skipped
        ]
    if kernel_rows:
        kb = {(r["method"], r["voxel_mm"]): r for r in kernel_rows}
        ks = sorted({r["voxel_mm"] for r in kernel_rows}, reverse=True)
        out += [
            "",
            "All-pairs kernels alone (float32, steady state, output in point order): block",
            "Gauss-Seidel vs relaxation vs blocked Floyd-Warshall",
            "",
            "| voxel | N | gauss_seidel | GS G(min,+)/s | GS passes | relax | relax G(min,+)/s "
            "| relax sweeps | blocked FW | FW tile products |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for v in ks:
            gs, r = kb.get(("kernel_gauss_seidel", v)), kb.get(("kernel_relax", v))
            f = kb.get(("kernel_floyd_warshall", v))
            n = (gs or r or f or {}).get("n_points", 0)

            def k(row, key, fmt="{:.1f}"):
                return fmt.format(row[key]) if row and row.get(key) is not None else "—"

            out.append(
                f"| {v:g} mm | {n:,} | {_fmt(gs)} | {k(gs, 'gminplus_per_s')} | "
                f"{k(gs, 'sweeps', '{}')} | {_fmt(r)} | {k(r, 'gminplus_per_s')} | "
                f"{k(r, 'sweeps', '{}')} | {_fmt(f)} | {k(f, 'tile_products', '{}')} |"
            )
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--voxel-mm", type=float, nargs="+", default=[50, 40, 30, 25, 20, 15])
    p.add_argument("--json", type=Path, default=Path("experiments/results/isomap_cpu.json"))
    p.add_argument("--md", type=Path, default=None, help="markdown table (default: JSON's .md)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--methods", nargs="+", default=METHODS, choices=METHODS)
    p.add_argument(
        "--all-pairs-max-n",
        type=int,
        default=15000,
        help="skip all-pairs methods (minutes, GBs) above this many points",
    )
    p.add_argument("--kernels", type=float, nargs="*", default=None,
                   help="also time gauss_seidel, relax and blocked FW alone at these voxel sizes")
    p.add_argument("--kernel-methods", nargs="+", default=KERNELS, choices=KERNELS)
    p.add_argument("--no-vector-flag", action="store_true")
    p.add_argument("--merge", action="store_true", help="update rows of an existing --json")
    p.add_argument("--timeout", type=float, default=900)
    p.add_argument("--worker", nargs=2, metavar=("METHOD", "VOXEL_MM"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(a.worker[0], float(a.worker[1]), a.repeats)))
        return 0
    from nssjax.synth import demo_volume

    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = []
    for v in a.voxel_mm:
        n = demo_volume(v).n_occupied
        for m in a.methods:
            if m in ALL_PAIRS and n > a.all_pairs_max_n:
                rows.append({"method": m, "voxel_mm": v, "n_points": n,
                             "skipped": f"all pairs at N={n} takes minutes and GBs "
                                        f"(--all-pairs-max-n {a.all_pairs_max_n})"})
                continue
            row = run_one(m, v, a.repeats, not a.no_vector_flag, a.timeout)
            row.setdefault("n_points", n)
            row["measured"] = stamp
            rows.append(row)
            print(json.dumps({k: row.get(k) for k in
                              ("method", "voxel_mm", "n_points", "seconds", "compile_seconds",
                               "peak_mb", "skipped", "error")}), flush=True)
    kernel_rows = []
    for v in a.kernels or []:
        for m in a.kernel_methods:
            row = run_one(m, v, a.repeats, not a.no_vector_flag, a.timeout)
            kernel_rows.append(row)
            print(json.dumps({k: row.get(k) for k in ("method", "voxel_mm", "seconds", "error")}),
                  flush=True)
    a.json.parent.mkdir(parents=True, exist_ok=True)
    kpath = a.json.with_name(a.json.stem + "_kernels.json")
    if a.merge and a.json.exists():
        new = {(r["method"], r["voxel_mm"]) for r in rows}
        old = [r for r in json.loads(a.json.read_text()) if (r["method"], r["voxel_mm"]) not in new]
        rows = old + rows
        if kpath.exists():
            knew = {(r["method"], r["voxel_mm"]) for r in kernel_rows}
            kernel_rows = [r for r in json.loads(kpath.read_text())
                           if (r["method"], r["voxel_mm"]) not in knew] + kernel_rows
    _write(a.json, json.dumps(rows, indent=1) + "\n")
    if kernel_rows:
        _write(kpath, json.dumps(kernel_rows, indent=1) + "\n")
    meta = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": "python experiments/bench_isomap.py " + " ".join(argv or sys.argv[1:]),
    }
    md = a.md or a.json.with_suffix(".md")
    _write(md, markdown(rows, kernel_rows, meta))
    print(md.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
