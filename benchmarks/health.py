"""Overhead of simulate's run-health checks on a 512^2 run.

Three variants of the same compiled scan (periodic grid, m = 3, float32, saves every 10 steps):
``off`` (no checks: the internal switch), ``default`` (what ``simulate`` always checks: a non-finite
state, from one reduction of the new state per step) and ``all`` (plus ``max_displacement`` every
step and ``max_energy_residual`` at every save). Repeats are interleaved; the minimum wall time of
each variant is compared with ``off``'s, measured in the same run. Times are CPU seconds of the
process (all threads), not wall time, so that other jobs on a shared machine do not count.

Usage: ``python benchmarks/health.py [--n 512] [--steps 40] [--repeats 5] [--dtype float32]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
import harness  # noqa: E402

import peridax as pdx  # noqa: E402
from peridax.integrate import _simulate as _integrate  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=512)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    args = parser.parse_args()
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.dtype(args.dtype)
    n = args.n
    material = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / n)
    model = pdx.Model(material, pdx.Grid((n, n), 1.0 / n))
    x = model.grid.coordinates()
    u0 = (1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) * jnp.sin(4 * jnp.pi * x[..., 1])).astype(dtype)
    v0 = jnp.zeros_like(u0)
    dt = jnp.asarray(0.9 * float(model.stable_time_step()), dtype)
    variants = {
        "off": _integrate._Limits(None, None, enabled=False),
        "default": _integrate._Limits.make(None, None, dtype),
        "all": _integrate._Limits.make(1.0, 0.5, dtype),
    }

    def once(limits):
        start = time.process_time()  # CPU time of all threads: robust to other processes sharing the cores
        sol = _integrate._run(model, u0, v0, dt, None, None, args.steps // 10, 10, limits, False, jnp.asarray(0), "autodiff")
        jax.block_until_ready(sol)
        return time.process_time() - start, sol

    for limits in variants.values():
        once(limits)  # compile
    walls = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, limits in variants.items():
            wall, sol = once(limits)
            walls[name].append(wall)
            assert int(sol.first_bad_step) == -1
    best = {name: min(w) for name, w in walls.items()}
    rows = {
        name: {
            "min_s": best[name],
            "median_s": float(np.median(w)),
            "per_step_ms": 1e3 * best[name] / args.steps,
            "overhead_vs_off": best[name] / best["off"] - 1,
        }
        for name, w in walls.items()
    }
    print(
        f"run health overhead, {n}^2 periodic, m = 3 ({len(model.offsets)} bonds per node), {args.dtype}, {args.steps} steps, min of {args.repeats}"
    )
    print(f"{'variant':10s} {'min cpu s':>9s} {'median':>9s} {'ms/step':>9s} {'overhead':>9s}")
    for name, r in rows.items():
        print(f"{name:10s} {r['min_s']:9.3f} {r['median_s']:9.3f} {r['per_step_ms']:9.2f} {100 * r['overhead_vs_off']:+8.2f}%")
    result = {
        "grid": f"{n}^2",
        "dtype": args.dtype,
        "steps": args.steps,
        "repeats": args.repeats,
        "clock": "process CPU time (all threads)",
        "variants": rows,
    }
    path = harness.RESULTS / "health.json"
    harness.write_json(path, result)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
