#!/usr/bin/env bash
# Throughput and Pareto benchmarks on a GPU, in under 5 minutes.
#
#   bash benchmarks/gpu.sh [PYTHON]     # results in benchmarks/results/gpu-<card>/
#
# Needs a JAX with a GPU backend (e.g. pip install -e ".[bench]" "jax[cuda12]").
# The CPU reference kernels (C/OpenMP, Numba, NumPy) run on the host as usual, so
# the ratios compare the GPU against this host's CPU in the same run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
backend=$("$PY" -c 'import jax; print(jax.default_backend())')
if [ "$backend" != "gpu" ]; then
    echo "gpu.sh: JAX's default backend is '$backend', not 'gpu'; install a CUDA build of jax" >&2
    exit 2
fi
card=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1 | tr -c 'A-Za-z0-9\n' '-' | tr -s '-')
out="benchmarks/results/gpu-${card}"
mkdir -p "$out"
nvidia-smi > "$out/nvidia-smi.txt"
# throughput: peridax on the GPU at 512^2 .. 2048^2, m = 3 and 12; CPU references at 512^2
timeout 90 "$PY" benchmarks/throughput.py --grids 512 1024 2048 --ratios 3 12 --out "$out/throughput.json" | tee "$out/throughput.txt" || echo "gpu.sh: throughput stopped early (rc $?)" >&2
# Pareto, standing wave: two horizons, four ratios, every quadrature, both precisions, dt = 0.9 stable (64 runs)
timeout 100 "$PY" benchmarks/pareto.py --scenes wave --horizons 0.125 0.0625 --ratios 2 3 4 6 --fractions 0.9 --out "$out/pareto.json" | tee "$out/pareto.txt" || echo "gpu.sh: wave Pareto stopped early (rc $?)" >&2
# Pareto, mode III crack: two resolutions, m = 3 and 4, against a reference at n = 48 (into the same file)
timeout 90 "$PY" benchmarks/pareto.py --scenes crack --crack-resolutions 16 32 --crack-ratios 3 4 --crack-fractions 0.8 \
    --crack-reference 48 --out "$out/pareto.json" | tee -a "$out/pareto.txt" || echo "gpu.sh: crack Pareto stopped early (rc $?)" >&2
echo "gpu.sh: results in $out"
