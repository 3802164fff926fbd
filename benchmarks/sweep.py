"""Sweeps against a Python loop of single ``simulate`` runs (members x grid sizes), sweep_memory against XLA, sharding.

Run: ``PYTHONPATH=. python benchmarks/sweep.py`` (``--quick`` for a smoke run, ``--sharded`` to
add the host-device sharding table). Prints the tables and writes ``benchmarks/results/sweep.json``.

Sweep versus loop: ``B`` members of one stencil (m = 3, exponential potential, linear J, ``f_inf``
varied by member so that every member is its own run) on a periodic grid; the loop calls
``pdx.simulate`` per member (one compile: the members share their static configuration), the
sweep ``pdx.batch.sweep(save="state")`` (the same saves as ``simulate``) with its default batching
(``chunk=None``: as many members per ``vmap`` as fit one core's L2 cache), ``chunk=1`` and one
``vmap`` of the whole batch. The variants take turns, round after round (in reverse order every
other round), and the table gives the median of the rounds: per-member wall seconds after
compilation, and compile seconds (first call minus the median) apart. The machine may be shared:
the JSON records the load average before and after.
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
import harness  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import peridax as pdx  # noqa: E402
from peridax.batch import _memory as _memory  # noqa: E402
from peridax.batch import _sweep as _sweep  # noqa: E402

N, H = 64, 1 / 64
M_MIN, M_MAX = 1.5, 3.0


def members(n: int, batch: int):
    """``batch`` models of one stencil (m = 3) on an ``n x n`` periodic unit square, a standing wave, half the stable step."""
    grid = pdx.Grid((n, n), 1 / n, "periodic")
    models = [
        pdx.Model(pdx.Material(pdx.Exponential(1.0, 0.01 * (1 + 0.05 * i)), pdx.Linear(), horizon=3 / n), grid)
        for i in range(batch)
    ]
    x = grid.coordinates()
    u0 = 0.02 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1])
    dt = 0.5 * min(float(m.stable_time_step()) for m in models)
    return models, u0, jnp.zeros_like(u0), dt


def rounds(calls: dict, repeats: int) -> dict:
    """First-call and median wall seconds of each call; the calls take turns (reversed every other round)."""
    first = {}
    for name, call in calls.items():
        t0 = time.perf_counter()
        jax.block_until_ready(call())
        first[name] = time.perf_counter() - t0
    times: dict = {name: [] for name in calls}
    for r in range(repeats):
        for name, call in list(calls.items())[:: 1 if r % 2 == 0 else -1]:
            t0 = time.perf_counter()
            jax.block_until_ready(call())
            times[name].append(time.perf_counter() - t0)
    return {
        name: dict(median_s=float(np.median(t)), runs_s=t, compile_s=max(0.0, first[name] - float(np.median(t))))
        for name, t in times.items()
    }


def sweep_vs_loop(n: int, batch: int, steps: int, repeats: int) -> dict:
    models, u0, v0, dt = members(n, batch)
    auto = _memory.auto_chunk(models[0], batch, u0.dtype, jax.default_backend())

    def loop():
        return [pdx.simulate(m, u0, v0, dt=dt, steps=steps, save_every=steps) for m in models]

    def swept(chunk):
        return lambda: pdx.batch.sweep(models, u0, v0, dt=dt, steps=steps, save_every=steps, save="state", chunk=chunk, devices=1)

    calls = {"loop": loop, "sweep": swept(None), "chunk=1": swept(1), "one vmap": swept(batch)}
    same = {"chunk=1": 1, "one vmap": batch}  # a variant that is the chosen chunk is the sweep's own program: timed once
    t = rounds({k: c for k, c in calls.items() if same.get(k) != auto}, repeats)
    t.update({k: t["sweep"] for k, c in same.items() if c == auto})
    per_member = {k: v["median_s"] / batch for k, v in t.items()}
    return dict(
        grid=n,
        members=batch,
        steps=steps,
        auto_chunk=auto,
        working_set_bytes=_memory.member_working_set(models[0], u0.dtype),
        l2_bytes=_memory.cache_bytes(2),
        offsets=len(models[0].offsets),
        times=t,
        per_member_s=per_member,
        loop_over_sweep=per_member["loop"] / per_member["sweep"],
    )


def horizons_models(batch: int):
    grid = pdx.Grid((N, N), H, "periodic")
    radius = int(np.ceil(M_MAX + 0.5))
    horizons = np.linspace(M_MIN, M_MAX, batch) * H
    mats = [pdx.Material(pdx.Exponential(1.0, 0.01), pdx.Linear(), horizon=float(e)) for e in horizons]
    models = [pdx.Model(m, grid, stencil_radius=radius) for m in mats]
    x = grid.coordinates()
    u0 = 0.02 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1])
    return models, u0


def memory_check(batch: int, steps: int, save_every: int, save: str, chunk, dt: float) -> dict:
    """sweep_memory against the compiled sweep's own buffer analysis (arguments + outputs + temporaries - aliases)."""
    models, u0 = horizons_models(batch)
    kwargs = dict(dt=dt, steps=steps, save_every=save_every, save=save, chunk=chunk, devices=1)
    measured = _sweep.compiled_memory(models, u0, 0 * u0, **kwargs)
    live = _memory.auto_chunk(models[0], batch, u0.dtype, jax.default_backend()) if chunk is None else chunk
    est = pdx.batch.sweep_memory(pdx.batch.stack_models(models), batch, steps=steps, save_every=save_every, save=save, chunk=live)
    return dict(
        batch=batch,
        steps=steps,
        save_every=save_every,
        save=save,
        chunk=live,
        estimate_bytes=est.total,
        measured_bytes=measured,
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
    parser.add_argument("--sharded", action="store_true", help="add the host-device sharding table (a subprocess)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--memory-only", action="store_true", help="only the sweep_memory table (written to sweep_memory.json)")
    args = parser.parse_args()
    load = [os.getloadavg()[0]]
    plan = [(64, 40), (128, 10)] if args.quick else [(64, 100), (256, 10)]
    batches = (2, 8) if args.quick else (2, 8, 32)
    if args.memory_only:
        plan = []
    sweeps = []
    for n, steps in plan:
        for b in batches:
            sweeps.append(sweep_vs_loop(n, b, steps, args.repeats))
            r = sweeps[-1]
            print(
                f"  {n}^2, {b} members: ms per member { ({k: round(1e3 * v, 2) for k, v in r['per_member_s'].items()}) }",
                flush=True,
            )
            harness.write_json(harness.RESULTS / "sweep.json", dict(dtype="float64", sweeps=sweeps, partial=True), indent=2)
    print("per member: median wall ms after compilation (compile s); sweep = chunk=None, its chosen chunk in brackets")
    print(f"{'grid':>5} {'members':>7} {'loop':>14} {'sweep':>18} {'chunk=1':>14} {'one vmap':>14} {'loop/sweep':>10}")
    for r in sweeps:
        cell = {k: f"{1e3 * r['per_member_s'][k]:7.2f} ({r['times'][k]['compile_s']:4.1f})" for k in r["times"]}
        chosen = f"{cell['sweep']} [{r['auto_chunk']}]"
        print(
            f"{r['grid']:5d} {r['members']:7d} {cell['loop']:>14} {chosen:>18} "
            f"{cell['chunk=1']:>14} {cell['one vmap']:>14} {r['loop_over_sweep']:10.2f}"
        )
    steps = 20 if args.quick else 200
    models, _ = horizons_models(1)
    dt = 0.5 * float(models[0].stable_time_step())
    memory = [
        memory_check(b, steps, every, save, chunk, dt)
        for b, every, save, chunk in (
            (4, steps // 10, "u", None),
            (16, steps // 10, "u", None),
            (16, steps // 10, "u", 1),
            (16, 1, "norm", None),
            (16, steps // 10, "uv", 4),
            (16, steps // 10, "state", None),
        )
    ]
    print(f"\n{'batch':>5} {'save':>5} {'saves':>5} {'chunk':>5} {'estimate MiB':>12} {'XLA buffers MiB':>15} {'est/XLA':>7}")
    for r in memory:
        print(
            f"{r['batch']:5d} {r['save']:>5} {r['steps'] // r['save_every'] + 1:5d} {r['chunk']:5d} "
            f"{r['estimate_bytes'] / 2**20:12.2f} {r['measured_bytes'] / 2**20:15.2f} {r['ratio']:7.2f}"
        )
    out = dict(dtype="float64", sweeps=sweeps, memory=memory)
    if args.memory_only:
        harness.write_json(harness.RESULTS / "sweep_memory.json", dict(dtype="float64", memory=memory), indent=2)
        return
    if args.sharded:
        out["sharded"] = shard = sharded(steps, dt)
        print(f"\n{'host devices':>12} {'runs*steps/s':>13} {'speedup':>8}   (16 horizons, chunk=1)")
        for d, r in shard.items():
            print(f"{d:>12} {r['throughput']:13.1f} {r['speedup']:8.2f}")
    load.append(os.getloadavg()[0])
    out["load_average_1min"] = dict(start=load[0], end=load[1], cores=os.cpu_count())
    path = harness.RESULTS / "sweep.json"
    harness.write_json(path, out, indent=2)
    print(f"\nwrote {path}; load average {load[0]:.1f} -> {load[1]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
