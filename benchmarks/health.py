"""Overhead of simulate's run-health checks on a 512^2 run.

Two variants of the same run through ``pdx.simulate`` (periodic grid, m = 3, float32, saves every
10 steps): ``default`` (what ``simulate`` always checks: a non-finite state, from one reduction of
the new state per step; ``max_energy_residual=None``) and ``all`` (plus ``max_displacement`` every
step and ``max_energy_residual`` at every save). Repeats are interleaved; the minimum time of
``all`` is compared with ``default``'s, measured in the same run. Times are CPU seconds of the
process (all threads), not wall time, so that other jobs on a shared machine do not count.
(``results/health.json`` also holds an ``off`` variant, no checks at all, measured through an
internal switch that is no longer offered; its overheads are against ``off``.)

Usage: ``python -m benchmarks health [--n 512] [--steps 40] [--repeats 5] [--dtype float32] [--quick]``
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "health.json", quick="a 32^2 grid, 20 steps, 2 repeats")
    parser.add_argument("--n", type=int, default=512)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    args = parser.parse_args(argv)
    if args.quick:
        args.n, args.steps, args.repeats = 32, 20, 2
    with harness.precision(args.dtype == "float64" or jax.config.jax_enable_x64):
        return measure(args)


def measure(args) -> dict:
    """Time the two variants in turns; print and write the table."""
    dtype = jnp.dtype(args.dtype)
    n = args.n
    material = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / n)
    model = pdx.Model(material, pdx.Grid((n, n), 1.0 / n))
    x = model.grid.coordinates()
    u0 = (1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) * jnp.sin(4 * jnp.pi * x[..., 1])).astype(dtype)
    v0 = jnp.zeros_like(u0)
    dt = jnp.asarray(0.9 * float(model.stable_time_step()), dtype)
    variants = {"default": dict(max_energy_residual=None), "all": dict(max_displacement=1.0, max_energy_residual=0.5)}

    def once(limits):
        start = time.process_time()  # CPU time of all threads: robust to other processes sharing the cores
        sol = pdx.simulate(model, u0, v0, dt=dt, steps=args.steps, save_every=10, **limits)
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
            "overhead_vs_default": best[name] / best["default"] - 1,
        }
        for name, w in walls.items()
    }
    print(
        f"run health overhead, {n}^2 periodic, m = 3 ({len(model.offsets)} bonds per node), {args.dtype}, {args.steps} steps, min of {args.repeats}"
    )
    print(f"{'variant':10s} {'min cpu s':>9s} {'median':>9s} {'ms/step':>9s} {'overhead':>9s}")
    for name, r in rows.items():
        print(
            f"{name:10s} {r['min_s']:9.3f} {r['median_s']:9.3f} {r['per_step_ms']:9.2f} {100 * r['overhead_vs_default']:+8.2f}%"
        )
    result = {
        "grid": f"{n}^2",
        "dtype": args.dtype,
        "steps": args.steps,
        "repeats": args.repeats,
        "clock": "process CPU time (all threads)",
        "variants": rows,
    }
    out = harness.write_json(args.out, result)
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
