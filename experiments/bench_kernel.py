"""The (min,+) kernel's distance to the hardware (issue 23, item 4): one Gauss-Seidel pass over every
group of the demo body's voxel graph, by the jitted JAX kernel and by a plain C loop compiled for this
machine, side by side.

A *pass* is what the all-pairs geodesic kernel repeats (``nssjax.manifold._gauss_seidel``): for each
group of ``group`` nodes in sweep order, its rows of the node-major block ``D`` ``(n_pad, chunk)`` are
lowered by the sparse (min,+) product over its ``k_pad`` neighbour slots, then by the dense
(min,+) product with the group's closure ``(group, group)``, and written back before the next group
reads them. (min,+) pairs of a pass: ``n_pad * chunk * (k_pad + group)``.

- **JAX**: the kernel's own group update (``_update``) in a ``fori_loop`` over the groups, jitted
  (compile time apart), on the tables the geodesic solver builds (``gauss_seidel._tables``).
- **C reference**, two of them (this benchmark only, never part of nssjax), compiled with
  ``gcc -O3 -march=native``: *plain*, the same pass written as loops, the innermost over the chunk's
  contiguous columns (the compiler vectorizes it for the machine's SIMD width); *intrinsics*,
  hand-vectorized with AVX: each row's running minimum over 32 columns held in four registers while
  the neighbour rows (then the closure's columns) stream past. The faster is the reference. Same
  inputs, and the outputs are compared with JAX's element for element (min and + in float32 round
  the same in any order).
- **the whole kernel**: ``GaussSeidel().all_pairs`` on the same graph (its passes, group skipping and
  chunk loop), its (min,+) pairs counted as the solver counts them, per second.

Times: median of ``--repeats`` runs, one core (run it under ``taskset -c N``). The ratio of JAX's rate
to C's is the issue's "kernel >= 25% of the hand-vectorized reference".

    taskset -c 0 python experiments/bench_kernel.py --voxel-mm 50 25 20 --md experiments/results/kernel_cpu.md
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from nssjax.io.atomic import atomic_open
from nssjax.manifold._gauss_seidel import _update
from nssjax.manifold._padding import bucket_size
from nssjax.manifold.gauss_seidel import GaussSeidel, _tables
from nssjax.manifold.neighbours import volume_graph
from nssjax.synth.groundtruth import demo_volume

C_PASS = r"""
#include <math.h>
/* One forward Gauss-Seidel pass over all groups: D (n_pad, S) node-major, row-major floats;
   nbr/w (n_pad, K); W (ng, G, G). acc: scratch (G, S). */
void gs_pass(float *D, const int *nbr, const float *w, const float *W, int n_pad, int S, int K, int G,
             float *acc) {
    int ng = n_pad / G;
    for (int g = 0; g < ng; g++) {
        int r0 = g * G;
        for (int i = 0; i < G; i++) {
            float *a = acc + (long)i * S;
            const float *own = D + (long)(r0 + i) * S;
            for (int s = 0; s < S; s++) a[s] = own[s];
            for (int k = 0; k < K; k++) {
                float wk = w[(long)(r0 + i) * K + k];
                const float *src = D + (long)nbr[(long)(r0 + i) * K + k] * S;
                for (int s = 0; s < S; s++) { float v = src[s] + wk; a[s] = v < a[s] ? v : a[s]; }
            }
        }
        const float *Wg = W + (long)g * G * G;
        for (int i = 0; i < G; i++) {
            float *out = D + (long)(r0 + i) * S;
            for (int s = 0; s < S; s++) out[s] = INFINITY;
            for (int j = 0; j < G; j++) {
                float wij = Wg[i * G + j];
                const float *a = acc + (long)j * S;
                for (int s = 0; s < S; s++) { float v = a[s] + wij; out[s] = v < out[s] ? v : out[s]; }
            }
        }
    }
}

/* The same pass hand-vectorized (AVX intrinsics): for each row and each block of 32 columns, the
   running minimum stays in four 8-float registers while the slots (then the closure's columns)
   stream past. S a multiple of 32. Without AVX it is the plain loop. */
#ifdef __AVX__
#include <immintrin.h>
void gs_pass_blocked(float *D, const int *nbr, const float *w, const float *W, int n_pad, int S, int K,
                     int G, float *acc) {
    int ng = n_pad / G;
    for (int g = 0; g < ng; g++) {
        int r0 = g * G;
        for (int i = 0; i < G; i++) {
            const int *ni = nbr + (long)(r0 + i) * K;
            const float *wi = w + (long)(r0 + i) * K;
            const float *own = D + (long)(r0 + i) * S;
            float *a = acc + (long)i * S;
            for (int s0 = 0; s0 < S; s0 += 32) {
                __m256 m0 = _mm256_loadu_ps(own + s0), m1 = _mm256_loadu_ps(own + s0 + 8);
                __m256 m2 = _mm256_loadu_ps(own + s0 + 16), m3 = _mm256_loadu_ps(own + s0 + 24);
                for (int k = 0; k < K; k++) {
                    const float *src = D + (long)ni[k] * S + s0;
                    __m256 wk = _mm256_set1_ps(wi[k]);
                    m0 = _mm256_min_ps(m0, _mm256_add_ps(_mm256_loadu_ps(src), wk));
                    m1 = _mm256_min_ps(m1, _mm256_add_ps(_mm256_loadu_ps(src + 8), wk));
                    m2 = _mm256_min_ps(m2, _mm256_add_ps(_mm256_loadu_ps(src + 16), wk));
                    m3 = _mm256_min_ps(m3, _mm256_add_ps(_mm256_loadu_ps(src + 24), wk));
                }
                _mm256_storeu_ps(a + s0, m0); _mm256_storeu_ps(a + s0 + 8, m1);
                _mm256_storeu_ps(a + s0 + 16, m2); _mm256_storeu_ps(a + s0 + 24, m3);
            }
        }
        const float *Wg = W + (long)g * G * G;
        for (int i = 0; i < G; i++) {
            float *out = D + (long)(r0 + i) * S;
            for (int s0 = 0; s0 < S; s0 += 32) {
                __m256 m0 = _mm256_set1_ps(INFINITY), m1 = m0, m2 = m0, m3 = m0;
                for (int j = 0; j < G; j++) {
                    const float *aj = acc + (long)j * S + s0;
                    __m256 wij = _mm256_set1_ps(Wg[i * G + j]);
                    m0 = _mm256_min_ps(m0, _mm256_add_ps(_mm256_loadu_ps(aj), wij));
                    m1 = _mm256_min_ps(m1, _mm256_add_ps(_mm256_loadu_ps(aj + 8), wij));
                    m2 = _mm256_min_ps(m2, _mm256_add_ps(_mm256_loadu_ps(aj + 16), wij));
                    m3 = _mm256_min_ps(m3, _mm256_add_ps(_mm256_loadu_ps(aj + 24), wij));
                }
                _mm256_storeu_ps(out + s0, m0); _mm256_storeu_ps(out + s0 + 8, m1);
                _mm256_storeu_ps(out + s0 + 16, m2); _mm256_storeu_ps(out + s0 + 24, m3);
            }
        }
    }
}
#else
void gs_pass_blocked(float *D, const int *nbr, const float *w, const float *W, int n_pad, int S, int K,
                     int G, float *acc) {
    gs_pass(D, nbr, w, W, n_pad, S, K, G, acc);
}
#endif
"""


def build_c(folder: Path):
    """Compile the C pass; None (and why) where no C compiler is at hand."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None, "no C compiler (gcc or cc) on PATH"
    src, lib = folder / "gs_pass.c", folder / "gs_pass.so"
    src.write_text(C_PASS)
    flags = ["-O3", "-march=native", "-fno-math-errno", "-shared", "-fPIC"]
    subprocess.run([cc, *flags, str(src), "-o", str(lib)], check=True)
    so = ctypes.CDLL(str(lib))
    f32p = np.ctypeslib.ndpointer(np.float32, flags="C_CONTIGUOUS")
    i32p = np.ctypeslib.ndpointer(np.int32, flags="C_CONTIGUOUS")
    for f in (so.gs_pass, so.gs_pass_blocked):
        f.argtypes = [f32p, i32p, f32p, f32p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, f32p]
        f.restype = None
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    return so, f"{version}; {' '.join(flags[:3])}"


@partial(jax.jit, static_argnames=("G",))
def jax_pass(D, nbr, w, W, G: int):
    """The kernel's group update over every group in order (one forward pass, no skipping)."""
    ng = W.shape[0]
    return lax.fori_loop(0, ng, lambda g, D: _update(g, D, nbr, w, W, G)[0], D)


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def measure(voxel_mm: float, repeats: int, c_lib) -> dict:
    vol = demo_volume(voxel_mm)
    graph = volume_graph(vol)
    solver = GaussSeidel()
    chunk = 64 if graph.n <= 2048 else 128
    G = solver.group
    n_pad = bucket_size(graph.n, chunk)
    (nbr, w, W, near), _, k_pad = _tables(graph, n_pad, G, jnp.float32)
    # a realistic block: the exact distances from the first chunk of sources, raised where they are
    # finite so that the pass has work to do (it lowers them back)
    full = solver.all_pairs(graph, "float32")
    D0 = np.asarray(full.distances)[:, :chunk].astype(np.float32)  # sweep order, node-major (symmetric)
    D0 = np.where(np.isfinite(D0), D0 * 1.5 + 1.0, np.inf).astype(np.float32)
    pairs = n_pad * chunk * (k_pad + G)
    row = {"voxel_mm": voxel_mm, "points": int(graph.n), "n_pad": int(n_pad), "chunk": chunk, "group": G,
           "k_pad": int(k_pad), "pairs_per_pass": int(pairs)}  # fmt: skip

    Dj = jnp.asarray(D0)
    t = time.perf_counter()
    out_j = jax_pass(Dj, nbr, w, W, G).block_until_ready()
    row["jax_compile_s"] = time.perf_counter() - t
    row["jax_pass_s"] = _median_time(lambda: jax_pass(Dj, nbr, w, W, G).block_until_ready(), repeats)
    row["jax_gpairs_per_s"] = pairs / row["jax_pass_s"] / 1e9

    if c_lib is not None:
        nbr_c = np.ascontiguousarray(np.asarray(nbr), dtype=np.int32)
        w_c = np.ascontiguousarray(np.asarray(w), dtype=np.float32)
        W_c = np.ascontiguousarray(np.asarray(W), dtype=np.float32)
        acc = np.empty((G, chunk), np.float32)

        copy_s = _median_time(D0.copy, repeats)
        same, rates = [], {}
        for name, fn in (("plain", c_lib.gs_pass), ("intrinsics", c_lib.gs_pass_blocked)):

            def c_pass(fn=fn):
                Dc = D0.copy()
                fn(Dc, nbr_c, w_c, W_c, n_pad, chunk, k_pad, G, acc)
                return Dc

            same.append(bool(np.array_equal(c_pass(), np.asarray(out_j))))
            sec = max(_median_time(c_pass, repeats) - copy_s, 1e-12)
            rates[name] = sec
            row[f"c_{name}_gpairs_per_s"] = pairs / sec / 1e9
        row["c_equals_jax"] = all(same)
        best = min(rates, key=rates.get)
        row["c_best"] = best
        row["c_pass_s"] = rates[best]
        row["c_gpairs_per_s"] = pairs / rates[best] / 1e9
        row["jax_over_c"] = row["jax_gpairs_per_s"] / row["c_gpairs_per_s"]

    # the whole kernel: passes, group skipping, the chunk loop
    t = time.perf_counter()
    solver.all_pairs(graph, "float32")
    first = time.perf_counter() - t
    times = []
    for _ in range(max(3, repeats // 3)):
        t = time.perf_counter()
        g = solver.all_pairs(graph, "float32")
        g.distances.block_until_ready()
        times.append(time.perf_counter() - t)
    row["kernel_first_s"] = first
    row["kernel_s"] = statistics.median(times)
    row["kernel_passes"] = int(g.sweeps)
    row["kernel_gpairs_per_s"] = g.minplus_ops / row["kernel_s"] / 1e9
    if "c_gpairs_per_s" in row:
        row["kernel_over_c"] = row["kernel_gpairs_per_s"] / row["c_gpairs_per_s"]
    return row


def markdown(r: dict) -> str:
    lines = [
        "# The (min,+) kernel against a C loop compiled for this machine (issue 23, item 4)", "",
        f"`{r['command']}`; {r['machine']}; jax {r['jax']}; C: {r['c']}; {r['when']}. One pass over every "
        "group of the demo body's voxel graph (see `experiments/bench_kernel.py`); median of "
        f"{r['repeats']} runs each; one core.", "",
        "| voxel | points | n_pad x chunk | group, slots | (min,+) pairs a pass | JAX pass ms | JAX G/s | C G/s plain, "
        "intrinsics | C best pass ms | JAX / C best | same result | whole kernel s (passes) | kernel G/s | "
        "kernel / C best | JAX compile s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for x in r["rows"]:
        def g(k, f="{:.2f}", x=x):
            return f.format(x[k]) if x.get(k) is not None else "-"

        lines.append(
            f"| {x['voxel_mm']:g} mm | {x['points']:,} | {x['n_pad']:,} x {x['chunk']} | {x['group']}, {x['k_pad']} "
            f"| {x['pairs_per_pass'] / 1e6:.1f} M | {x['jax_pass_s'] * 1e3:.2f} | {g('jax_gpairs_per_s')} | "
            f"{g('c_plain_gpairs_per_s')}, {g('c_intrinsics_gpairs_per_s')} | "
            f"{x['c_pass_s'] * 1e3 if 'c_pass_s' in x else float('nan'):.2f} | "
            f"{g('jax_over_c')} | {x.get('c_equals_jax', '-')} | {g('kernel_s', '{:.3f}')} ({x['kernel_passes']}) | "
            f"{g('kernel_gpairs_per_s')} | {g('kernel_over_c')} | {g('jax_compile_s')} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxel-mm", type=float, nargs="+", default=[50.0, 25.0, 20.0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--md", type=Path, default=None)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        c_lib, c_info = build_c(Path(tmp))
        rows = []
        for v in a.voxel_mm:
            rows.append(measure(v, a.repeats, c_lib))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    r = {"command": "python experiments/bench_kernel.py " + " ".join(argv if argv is not None else sys.argv[1:]),
         "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, affinity {sorted(os.sched_getaffinity(0))}",
         "jax": jax.__version__, "c": c_info, "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
         "repeats": a.repeats, "rows": rows}  # fmt: skip
    if a.json:
        with atomic_open(a.json, "w") as f:
            json.dump(r, f, indent=1)
    if a.md:
        with atomic_open(a.md, "w") as f:
            f.write(markdown(r))
    print(markdown(r))
    return r


if __name__ == "__main__":
    main()
