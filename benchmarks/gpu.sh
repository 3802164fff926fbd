#!/usr/bin/env bash
# Throughput, Pareto and roofline benchmarks on a GPU, in about 7 minutes.
#
#   bash benchmarks/gpu.sh [PYTHON]     # results in benchmarks/results/gpu-<card>/
#
# Needs a JAX with a GPU backend (e.g. pip install -e ".[bench]" "jax[cuda12]").
# The CPU reference kernels (C/OpenMP, Numba, NumPy) run on the host as usual, so
# the ratios compare the GPU against this host's CPU in the same run.
# Self-checking: exits 2, before any benchmark, when no GPU is visible (no nvidia-smi, no
# GPU listed, or JAX's default backend is not 'gpu'); exits 1 when a benchmark failed or
# its results were not made on the GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
if ! command -v nvidia-smi >/dev/null 2>&1 || ! nvidia-smi -L 2>/dev/null | grep -q '^GPU'; then
    echo "gpu.sh: no NVIDIA GPU visible (nvidia-smi missing or lists no GPU); nothing was run" >&2
    exit 2
fi
backend=$("$PY" -c 'import jax; print(jax.default_backend())')
if [ "$backend" != "gpu" ]; then
    echo "gpu.sh: JAX's default backend is '$backend', not 'gpu'; install a CUDA build of jax; nothing was run" >&2
    exit 2
fi
card=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1 | tr -c 'A-Za-z0-9\n' '-' | tr -s '-')
out="benchmarks/results/gpu-${card}"
mkdir -p "$out"
nvidia-smi > "$out/nvidia-smi.txt"
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory --format=csv >> "$out/nvidia-smi.txt"
failed=0
step() {  # step NAME TIMEOUT LOG COMMAND...: run it (its table appended to LOG), note a failure and go on
    local name=$1 limit=$2 log=$3
    shift 3
    timeout "$limit" "$@" | tee -a "$log" || { echo "gpu.sh: $name failed or stopped early (rc $?)" >&2; failed=1; }
}
# throughput: peridax on the GPU at 512^2 .. 2048^2, m = 3 and 12; CPU references at 512^2
step throughput 90 "$out/throughput.txt" "$PY" -m benchmarks throughput --grids 512 1024 2048 --ratios 3 12 --out "$out/throughput.json"
# roofline: the force at 4096^2 and 8192^2 against a stream copy's bandwidth, measured in the same child
step roofline 150 "$out/roofline.txt" "$PY" -m benchmarks large_grid --grids 4096 8192 --roofline --timeout 70 --out "$out/roofline.json"
# Pareto, standing wave: two horizons, four ratios, every quadrature, both precisions, dt = 0.9 stable (64 runs)
step "wave Pareto" 100 "$out/pareto.txt" "$PY" -m benchmarks pareto --scenes wave --horizons 0.125 0.0625 --ratios 2 3 4 6 --fractions 0.9 --out "$out/pareto.json"
# Pareto, mode III crack: two resolutions, m = 3 and 4, against a reference at n = 48 (into the same file)
step "crack Pareto" 90 "$out/pareto.txt" "$PY" -m benchmarks pareto --scenes crack --crack-resolutions 16 32 --crack-ratios 3 4 --crack-fractions 0.8 \
    --crack-reference 48 --out "$out/pareto.json"
# every results file must say it was made on the GPU, and the roofline rows must not be skipped
"$PY" - "$out" <<'PY' || failed=1
import json, pathlib, sys
bad = []
for path in sorted(pathlib.Path(sys.argv[1]).glob("*.json")):
    out = json.loads(path.read_text())
    if out.get("machine", {}).get("backend") != "gpu":
        bad.append(f"{path.name}: backend {out.get('machine', {}).get('backend')!r}")
    bad += [f"{path.name}: n = {r['n']} {r['skipped']}" for r in out.get("rows", []) if "skipped" in r and "roofline" in path.name]
if bad:
    sys.exit("gpu.sh: results not made on the GPU: " + "; ".join(bad))
PY
echo "gpu.sh: results in $out"
if [ "$failed" != 0 ]; then
    echo "gpu.sh: FAILED (see the messages above)" >&2
    exit 1
fi
