"""Throughput of vmapped horizon sweeps against a loop of single runs, padding cost, sharding, memory.

Run: ``PYTHONPATH=. python benchmarks/sweep.py`` (add ``--quick`` for a smoke run).
Prints a table and writes ``benchmarks/results/sweep.json``. Throughput is runs x steps
per second of wall time after compilation (compile time reported apart); ratios are
measured in one run on one machine. The sharded part runs in a subprocess with
``--xla_force_host_platform_device_count=4`` (host devices share the machine's cores).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import equinox as eqx  # noqa: E402
import harness  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import peridax as pdx  # noqa: E402
from peridax.batch import _sweep as _sweep  # noqa: E402

N, H = 64, 1 / 64
M_MIN, M_MAX = 1.5, 3.0


def setup(batch: int):
    grid = pdx.Grid((N, N), H, "periodic")
    mat = pdx.Material(pdx.Exponential(1.0, 0.01), pdx.Linear(), horizon=M_MAX * H)
    horizons = list(np.linspace(M_MIN, M_MAX, batch) * H) if batch > 1 else [M_MAX * H]
    x = grid.coordinates()
    u0 = 0.02 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1])
    return grid, mat, horizons, u0, jnp.zeros_like(u0)


def timed(fn, repeat=3):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return first - best, best


def vmapped_vs_loop(batch: int, steps: int, dt: float):
    grid, mat, horizons, u0, v0 = setup(batch)
    compile_s, run_s = timed(
        lambda: pdx.horizon_sweep(mat, grid, horizons, u0, v0, dt=dt, steps=steps, save_every=steps, save="norm", devices=1).saved
    )
    map_compile, map_s = timed(
        lambda: (
            pdx.horizon_sweep(
                mat, grid, horizons, u0, v0, dt=dt, steps=steps, chunk=1, save_every=steps, save="norm", devices=1
            ).saved
        )
    )
    singles = [pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(e)), grid) for e in horizons]
    loop_compile, loop_run = 0.0, 0.0
    for m in singles:
        c, r = timed(lambda m=m: pdx.batch.sweep([m], u0, v0, dt=dt, steps=steps, save_every=steps, save="norm", devices=1).saved)
        loop_compile, loop_run = loop_compile + c, loop_run + r
    radius = int(np.ceil(M_MAX + 0.5))
    padded_k = (2 * radius + 1) ** 2 - 1
    own_k = [len(m.offsets) for m in singles]
    return dict(
        batch=batch,
        steps=steps,
        vmapped_s=run_s,
        vmapped_compile_s=compile_s,
        chunk1_s=map_s,
        chunk1_compile_s=map_compile,
        chunk1_throughput=batch * steps / map_s,
        loop_s=loop_run,
        loop_compile_s=loop_compile,
        vmapped_throughput=batch * steps / run_s,
        loop_throughput=batch * steps / loop_run,
        padded_offsets=padded_k,
        own_offsets=own_k,
        padding_factor=batch * padded_k / sum(own_k),
    )


def memory_check(batch: int, steps: int, save_every: int, save: str, dt: float):
    grid, mat, horizons, u0, v0 = setup(batch)
    radius = int(np.ceil(M_MAX + 0.5))
    models = [pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(e)), grid, stencil_radius=radius) for e in horizons]
    stacked = pdx.batch.stack_models(models)
    args = (stacked, jnp.broadcast_to(u0, (batch, N, N)), jnp.broadcast_to(v0, (batch, N, N)), jnp.full((batch,), dt))
    observe = _sweep.observer(save, grid.cell_area)
    run_batch = eqx.filter_jit(_sweep._run_batch.__wrapped__)  # peridax's jit wrapper has no .lower: the plain filter_jit
    compiled = run_batch.lower(*args, steps, save_every, observe, batch, None).compile().compiled
    mem = compiled.memory_analysis()
    measured = mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes - mem.alias_size_in_bytes
    est = pdx.batch.sweep_memory(stacked, batch, steps=steps, save_every=save_every, save=save)
    return dict(
        batch=batch,
        steps=steps,
        save_every=save_every,
        save=save,
        estimate_bytes=est.total,
        measured_bytes=int(measured),
        temp_bytes=int(mem.temp_size_in_bytes),
        ratio=est.total / measured,
    )


SHARDED = """
import json, time, jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np, peridax as pdx
sys_args = json.loads({args!r})
grid = pdx.Grid(({n}, {n}), {h}, "periodic")
mat = pdx.Material(pdx.Exponential(1.0, 0.01), pdx.Linear(), horizon={mmax} * {h})
horizons = list(np.linspace({mmin}, {mmax}, 16) * {h})
x = grid.coordinates()
u0 = 0.02 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1])
out = {{}}
for d in (1, 2, 4):
    run = lambda: pdx.horizon_sweep(mat, grid, horizons, u0, jnp.zeros_like(u0), dt=sys_args["dt"], chunk=1,
                                    steps=sys_args["steps"], save_every=sys_args["steps"], save="norm", devices=d).saved
    jax.block_until_ready(run())
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter(); jax.block_until_ready(run()); best = min(best, time.perf_counter() - t0)
    out[d] = best
print("RESULT" + json.dumps(out))
"""


def sharded(steps: int, dt: float):
    code = SHARDED.format(args=json.dumps(dict(steps=steps, dt=dt)), n=N, h=H, mmin=M_MIN, mmax=M_MAX)
    env = dict(
        os.environ,
        XLA_FLAGS="--xla_force_host_platform_device_count=4",
        JAX_PLATFORMS="cpu",
        PYTHONPATH=str(Path(__file__).resolve().parents[1]),
    )
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    times = json.loads([s for s in proc.stdout.splitlines() if s.startswith("RESULT")][-1][6:])
    return {d: dict(seconds=t, throughput=16 * steps / t, speedup=times["1"] / t) for d, t in times.items()}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    steps = 20 if args.quick else 200
    grid, mat, *_ = setup(1)
    dt = 0.5 * float(pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(M_MIN * H)), grid).stable_time_step())
    sweeps = [vmapped_vs_loop(b, steps, dt) for b in ((1, 4) if args.quick else (1, 4, 16))]
    print("runs x steps / s (compile s)")
    print(
        f"{'batch':>5} {'vmap (chunk=all)':>18} {'chunk=1 (lax.map)':>18} {'loop of own-stencil runs':>25} "
        f"{'vmap/loop':>9} {'padding x':>9}"
    )
    for r in sweeps:
        print(
            f"{r['batch']:5d} {r['vmapped_throughput']:9.1f} ({r['vmapped_compile_s']:4.1f}s) "
            f"{r['chunk1_throughput']:9.1f} ({r['chunk1_compile_s']:4.1f}s) {r['loop_throughput']:15.1f} ({r['loop_compile_s']:4.1f}s) "
            f"{r['vmapped_throughput'] / r['loop_throughput']:9.2f} {r['padding_factor']:9.2f}"
        )
    memory = [
        memory_check(b, steps, every, save, dt)
        for b, every, save in ((4, steps // 10, "u"), (16, steps // 10, "u"), (16, 1, "norm"), (16, steps // 10, "uv"))
    ]
    print(f"\n{'batch':>5} {'save':>5} {'saves':>5} {'estimate MiB':>12} {'XLA buffers MiB':>15} {'est/XLA':>7}")
    for r in memory:
        print(
            f"{r['batch']:5d} {r['save']:>5} {r['steps'] // r['save_every'] + 1:5d} {r['estimate_bytes'] / 2**20:12.2f} "
            f"{r['measured_bytes'] / 2**20:15.2f} {r['ratio']:7.2f}"
        )
    shard = sharded(steps, dt)
    print(f"\n{'host devices':>12} {'runs*steps/s':>13} {'speedup':>8}   (16 horizons, chunk=1)")
    for d, r in shard.items():
        print(f"{d:>12} {r['throughput']:13.1f} {r['speedup']:8.2f}")
    out = dict(grid=[N, N], m_range=[M_MIN, M_MAX], dtype="float64", sweeps=sweeps, memory=memory, sharded=shard)
    path = harness.RESULTS / "sweep.json"
    harness.write_json(path, out, indent=2)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
