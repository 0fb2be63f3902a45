#!/usr/bin/env bash
# The GPU check of issue 24: the Isomap benchmark, the NSS benchmark and the batched-frames benchmark
# (the landmark geodesic kernels, then the whole frame step of run_sequence: loop, vmap and lax.map,
# Config.frame_batching) on a GPU machine, each step under its own time limit, then
# experiments/results/gpu.md with the device, the versions, what frame_batching="auto" picks there,
# each step's status and wall time, and the three tables.
#
#   bash experiments/gpu_check.sh            # at most 9.2 minutes (the steps' limits); run with timeout_s 600
#   bash experiments/gpu_check.sh --quick    # 50 mm only, one repeat: about 2-3 minutes
#
# Runs with the machine's python3 (PYTHON=... to choose) and this checkout on PYTHONPATH (nssjax
# need not be installed). Refuses to write gpu.md unless JAX's backend is a GPU: a CPU run of this
# script is not a GPU table (NSSJAX_GPU_CHECK_DRY=1 runs the steps on any backend into a temporary
# folder, to try the script itself; gpu.md is then not written).
# Writes: experiments/results/{isomap,skeleton,batching}_gpu.{json,md} and experiments/results/gpu.md.
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # the benchmarks run one after the other, in subprocesses
QUICK=0
[[ "${1:-}" == "--quick" ]] && QUICK=1
DRY=${NSSJAX_GPU_CHECK_DRY:-0}
OUT=experiments/results
[[ "$DRY" == 1 ]] && OUT=$(mktemp -d)
rm -f "$OUT"/{isomap,skeleton,batching}_gpu.log

info=$("$PY" - <<'EOF'
import json, platform
import jax
devs = jax.devices()
print(json.dumps({"backend": jax.default_backend(), "jax": jax.__version__,
                  "devices": [d.device_kind for d in devs], "python": platform.python_version()}))
EOF
) || { echo "gpu_check: JAX does not import with $PY" >&2; exit 2; }
backend=$("$PY" -c "import json,sys; print(json.loads(sys.argv[1])['backend'])" "$info")
if [[ "$backend" != "gpu" && "$DRY" != 1 ]]; then
    echo "gpu_check: JAX's backend is '$backend', not a GPU; no table written (NSSJAX_GPU_CHECK_DRY=1 to try the steps)" >&2
    exit 3
fi
auto=$("$PY" -c "import nssjax, nssjax.frames_batched as fb; print(fb.frame_batching(nssjax.Config()))") ||
    { echo "gpu_check: nssjax does not import with $PY (a missing package: carry its wheel)" >&2; exit 2; }

if [[ "$QUICK" == 1 ]]; then
    ISO_VOX="50"; SKEL_VOX="50"; BATCH_VOX="50"; REPEATS=1; EVERY=6
else
    ISO_VOX="50 25 20"; SKEL_VOX="50 25"; BATCH_VOX="50 25"; REPEATS=3; EVERY=3
fi

steps=()
run_step() {  # name, time limit (s), command...
    local name=$1 limit=$2
    shift 2
    local t0=$SECONDS
    echo "gpu_check: $name: $*" >&2
    timeout "$limit" "$@" >>"$OUT/${name%%_*}_gpu.log" 2>&1
    local rc=$?
    local status=ok
    ((rc == 124)) && status="stopped after ${limit} s"
    ((rc != 0 && rc != 124)) && status="failed (exit $rc; see ${name%%_*}_gpu.log)"
    steps+=("| $name | $status | $((SECONDS - t0)) | \`$*\` |")
    echo "gpu_check: $name: $status in $((SECONDS - t0)) s" >&2
}

# 1. Isomap: nssjax exact and 256 landmarks (the CPU peers of bench_isomap are left out: not GPU rows),
#    one voxel size a step (--merge): a size that runs out of time leaves the others' rows
rm -f "$OUT/isomap_gpu.json" "$OUT/isomap_gpu_kernels.json"
for v in $ISO_VOX; do
    run_step "isomap_${v}mm" 80 "$PY" experiments/bench_isomap.py --voxel-mm "$v" --methods nssjax_exact \
        nssjax_landmark_256 --repeats "$REPEATS" --no-vector-flag --timeout 70 --merge --json "$OUT/isomap_gpu.json"
done
# 2. NSS: skeleton curves of the procedural motions, seconds per stage after compilation
run_step skeleton 140 "$PY" experiments/eval_skeleton.py --voxel-mm $SKEL_VOX --every "$EVERY" \
    --motions waving walking jumping_jacks --json "$OUT/skeleton_gpu.json"
# 3. Batched frames: landmark geodesics frame by frame against jax.vmap over the frames, then the whole
#    frame step (run_frames) with frame_batching "loop", "vmap" and "map"; the tables are written after
#    each voxel size and step, so a run stopped by the limit keeps what it measured
run_step batching 170 "$PY" experiments/bench_batching.py --voxel-mm $BATCH_VOX --frames 8 --repeats "$REPEATS" \
    --relax-at --steps kernels frames --json "$OUT/batching_gpu.json"

[[ "$DRY" == 1 ]] && { echo "gpu_check: dry run, results in $OUT; gpu.md not written" >&2; exit 0; }

{
    echo "# nssjax on a GPU: Isomap, NSS and batched frames"
    echo
    echo "$(date -u '+%Y-%m-%d %H:%M UTC'); \`bash experiments/gpu_check.sh${1:+ $1}\`."
    echo "GPU: $(nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo unknown)."
    echo "JAX: $info."
    echo "Config.frame_batching \"auto\" on this backend: \"$auto\" (nssjax.frames_batched)."
    echo
    echo "The tables below are the benchmarks' own: their headers name the host's CPUs; JAX ran on the GPU above."
    echo
    echo "| step | status | wall (s) | command |"
    echo "|---|---|---|---|"
    printf '%s\n' "${steps[@]}"
    for name in isomap skeleton batching; do
        echo
        echo "## $name"
        echo
        if [[ -s "$OUT/${name}_gpu.md" ]]; then sed -e 's/^# /### /' -e 's/(CPU)$/(GPU)/' "$OUT/${name}_gpu.md"; else echo "(no table: see ${name}_gpu.log)"; fi
    done
} >"$OUT/gpu.md.tmp" && mv "$OUT/gpu.md.tmp" "$OUT/gpu.md"
echo "gpu_check: wrote $OUT/gpu.md" >&2
