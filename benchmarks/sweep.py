"""Sweeps against a Python loop of single ``simulate`` runs (members x grid sizes), sweep_memory against XLA, sharding.

Run: ``python -m benchmarks sweep`` (``--quick`` for a smoke run, ``--sharded`` to add the
host-device sharding table). Prints the tables and writes ``benchmarks/results/sweep.json``;
``--chunks`` instead scans chunk sizes (1, 2, 4, 8 of 8 members) over grids and dtypes, the
measurements ``pdx.batch.auto_chunk``'s rule rests on, into ``results/sweep_chunks.json`` (or ``--out``);
``--memory-only`` writes the ``sweep_memory`` table alone to ``sweep_memory.json`` beside ``--out``.

Sweep versus loop: ``B`` members of one stencil (m = 3, exponential potential, linear J, ``f_inf``
varied by member so that every member is its own run) on a periodic grid; the loop calls
``pdx.simulate`` per member (one compile: the members share their static configuration), the
sweep ``pdx.batch.sweep(save="state")`` (the same saves as ``simulate``) with its default batching
(``chunk=None``: on a CPU the widest divisor of the batch of at least 8 members whose field fits
one core's L2 cache, else 1: a loop of single runs, no ``vmap``), ``chunk=1`` and one ``vmap`` of
the whole batch. The variants take turns, round after round (in reverse order every other round);
the table gives the best round (the least loaded) per member in wall seconds after compilation,
the spread (slowest / fastest round) and the compile seconds apart, the loop / sweep ratio of the
best wall and of the best process CPU seconds, and the median over rounds of each round's loop /
sweep ratio (the two calls of a round ran next to each other, under the same load). Every sweep
variant is checked to compile one program. A second table measures what the energy alarm's
energies at every save cost in a sweep saving ``"norm"``, against a save of ``simulate``. The machine may be shared: the JSON records the load average before and after.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness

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


def first_call(call) -> float:
    """Wall seconds of ``call()``'s first run (its compilation included)."""
    t0 = time.perf_counter()
    jax.block_until_ready(call())
    return time.perf_counter() - t0


def rounds(calls: dict, repeats: int, first: dict | None = None) -> dict:
    """Wall and process CPU seconds of every call, ``repeats`` rounds; the calls take turns (reversed every other round).

    The first call of each (compilation included; ``first``: already timed) is timed apart; ``best_s``
    (the least-loaded round) is the figure compared, ``spread`` = slowest / fastest round shows the noise.
    """
    first = {name: first_call(call) for name, call in calls.items()} if first is None else first
    times: dict = {name: [] for name in calls}
    cpu: dict = {name: [] for name in calls}
    for r in range(repeats):
        for name, call in list(calls.items())[:: 1 if r % 2 == 0 else -1]:
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(call())
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return {
        name: dict(
            best_s=min(t),
            rounds_s=t,
            median_s=float(np.median(t)),
            spread=max(t) / min(t),
            cpu_best_s=min(cpu[name]),
            compile_s=max(0.0, first[name] - min(t)),
        )
        for name, t in times.items()
    }


_BACKEND_COMPILES = [0]  # XLA programs compiled in this process since the listener was registered


def _count_compile(event: str, duration: float, **kwargs) -> None:
    if event == "/jax/core/compile/backend_compile_duration":  # one per program XLA compiles (jax.monitoring)
        _BACKEND_COMPILES[0] += 1


def compiles(call) -> tuple[int, float]:
    """Programs XLA compiles in ``call()``'s first run (JAX's backend-compile events), and its wall seconds."""
    if not getattr(compiles, "listening", False):
        jax.monitoring.register_event_duration_secs_listener(_count_compile)
        compiles.listening = True  # type: ignore[attr-defined]
    before = _BACKEND_COMPILES[0]
    seconds = first_call(call)
    return _BACKEND_COMPILES[0] - before, seconds


def runs(models, u0, v0, dt: float, steps: int):
    """The two ways to run ``models``: ``loop()`` calls ``simulate`` per member, ``swept(chunk)()`` one sweep.

    Both keep one save at the end, the sweep the saves ``simulate`` keeps (``save="state"``), on one device.
    """

    def loop():
        return [pdx.simulate(m, u0, v0, dt=dt, steps=steps, save_every=steps) for m in models]

    def swept(chunk):
        return lambda: pdx.batch.sweep(models, u0, v0, dt=dt, steps=steps, save_every=steps, save="state", chunk=chunk, devices=1)

    return loop, swept


def case(models, u0, steps: int) -> dict:
    """What a row of either table records about its runs: grid, members, steps, field size and the default chunk."""
    return dict(
        grid=u0.shape[0],
        members=len(models),
        steps=steps,
        field_bytes=u0.size * u0.dtype.itemsize,
        auto_chunk=pdx.batch.auto_chunk(models[0], len(models), u0.dtype, jax.default_backend()),
    )


def sweep_vs_loop(n: int, batch: int, steps: int, repeats: int) -> dict:
    models, u0, v0, dt = members(n, batch)
    row = case(models, u0, steps)
    auto = row["auto_chunk"]
    loop, swept = runs(models, u0, v0, dt, steps)
    calls = {"loop": loop, "sweep": swept(None), "chunk=1": swept(1), "one vmap": swept(batch)}
    same = {"chunk=1": 1, "one vmap": batch}  # a variant that is the chosen chunk is the sweep's own program: timed once
    calls = {k: c for k, c in calls.items() if same.get(k) != auto}
    first = {k: compiles(c) if k != "loop" else (0, first_call(c)) for k, c in calls.items()}
    t = rounds(calls, repeats, {k: v[1] for k, v in first.items()})
    t.update({k: t["sweep"] for k, c in same.items() if c == auto})
    per_member = {k: v["best_s"] / batch for k, v in t.items()}
    return dict(
        **row,
        offsets=len(models[0].offsets),
        compiles={k: v[0] for k, v in first.items() if k != "loop"},
        times=t,
        per_member_s=per_member,
        loop_over_sweep=per_member["loop"] / per_member["sweep"],
        loop_over_sweep_cpu=t["loop"]["cpu_best_s"] / t["sweep"]["cpu_best_s"],
        loop_over_sweep_rounds=float(np.median(np.divide(t["loop"]["rounds_s"], t["sweep"]["rounds_s"]))),
    )


def chunk_scan(n: int, batch: int, steps: int, dtype: str, chunks, repeats: int) -> dict:
    """Chunks of ``chunks`` members against ``chunk=1`` and the loop: what ``auto_chunk``'s rule rests on.

    ``batch`` members of :func:`members` in ``dtype`` (the run's dtype is the initial data's), each
    chunk size its own compiled sweep, all taking turns as in :func:`rounds`; per member, the best
    round's wall seconds, and ``chunk=1``'s best over each chunk's (above 1: the chunk is faster).
    """
    models, u0, v0, dt = members(n, batch)
    u0, v0 = u0.astype(dtype), v0.astype(dtype)
    loop, swept = runs(models, u0, v0, dt, steps)
    calls = {f"chunk={c}": swept(c) for c in chunks if batch % c == 0}
    calls["loop"] = loop
    t = rounds(calls, repeats)
    one = t["chunk=1"]["best_s"]
    return dict(
        **case(models, u0, steps),
        dtype=dtype,
        times=t,
        per_member_s={k: v["best_s"] / batch for k, v in t.items()},
        chunk_one_over={k: one / v["best_s"] for k, v in t.items()},
    )


CHUNK_SCAN = [(32, 3000, "float64"), (64, 1000, "float64"), (80, 600, "float64"), (128, 300, "float64"), (256, 100, "float64")]
CHUNK_SCAN += [(128, 300, "float32"), (256, 100, "float32"), (512, 30, "float32")]  # about 0.1 s per member and call


def print_chunk_scan(scan: list) -> None:
    chunks = sorted({int(k[6:]) for r in scan for k in r["times"] if k.startswith("chunk=")})
    print("chunk=1's best wall time over each variant's (above 1: faster than chunk=1); [the default chunk]")
    print(
        f"{'grid':>5} {'dtype':>8} {'members':>7} {'field KiB':>9} "
        + " ".join(f"{'chunk=' + str(c):>9}" for c in chunks)
        + f" {'loop':>6}"
    )
    for r in scan:
        ratio = r["chunk_one_over"]
        cells = " ".join(f"{ratio.get(f'chunk={c}', float('nan')):9.2f}" for c in chunks)
        print(
            f"{r['grid']:5d} {r['dtype']:>8} {r['members']:7d} {r['field_bytes'] / 2**10:9.0f} {cells} {ratio['loop']:6.2f}  [{r['auto_chunk']}]"
        )


def chunk_scan_table(quick: bool, repeats: int, path) -> dict:
    """``--chunks``: :func:`chunk_scan` of 8 members over ``CHUNK_SCAN`` (its first two rows, 10x fewer steps, with ``quick``), printed and written to ``path``."""
    load = [os.getloadavg()[0]]
    scan = []
    for n, steps, dtype in CHUNK_SCAN[:2] if quick else CHUNK_SCAN:
        scan.append(chunk_scan(n, 8, steps // 10 if quick else steps, dtype, (1, 2, 4, 8), repeats))
        print(
            f"  {n}^2 {dtype}: chunk=1 / chunk=c { ({k: round(v, 2) for k, v in scan[-1]['chunk_one_over'].items()}) }",
            flush=True,
        )
    print_chunk_scan(scan)
    load.append(os.getloadavg()[0])
    out = harness.write_json(
        path, dict(scan=scan, load_average_1min=dict(start=load[0], end=load[1], cores=os.cpu_count())), indent=2
    )
    print(f"wrote {path}")
    return out


def energy_cost(n: int, batch: int, steps: int, repeats: int) -> dict:
    """What the energy alarm's energies at every save cost: ``sweep(save="norm", save_every=1)`` with and without it.

    Against the same for ``simulate``, which keeps the energies at every save either way:
    ``simulate(save_every=1)`` against ``simulate(save_every=steps)``. Seconds per member.
    """
    models, u0, v0, dt = members(n, batch)
    kw = dict(dt=dt, steps=steps, save_every=1, save="norm", chunk=1, devices=1)
    calls = {
        "sweep norm, alarm on": lambda: pdx.batch.sweep(models, u0, v0, **kw),
        "sweep norm, alarm off": lambda: pdx.batch.sweep(models, u0, v0, max_energy_residual=None, **kw),
        "sweep norm, one save": lambda: pdx.batch.sweep(models, u0, v0, **{**kw, "save_every": steps}),
        "simulate, every step": lambda: [pdx.simulate(m, u0, v0, dt=dt, steps=steps, save_every=1) for m in models],
        "simulate, one save": lambda: [pdx.simulate(m, u0, v0, dt=dt, steps=steps, save_every=steps) for m in models],
    }
    t = rounds(calls, repeats)
    per = {k: v["best_s"] / batch for k, v in t.items()}
    return dict(
        grid=n,
        members=batch,
        steps=steps,
        times=t,
        per_member_s=per,
        alarm_cost_per_save_s=(per["sweep norm, alarm on"] - per["sweep norm, alarm off"]) / steps,
        simulate_save_cost_per_save_s=(per["simulate, every step"] - per["simulate, one save"]) / steps,
        step_s=per["sweep norm, one save"] / steps,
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
    measured = pdx.batch.compiled_memory(models, u0, 0 * u0, **kwargs)
    live = pdx.batch.auto_chunk(models[0], batch, u0.dtype, jax.default_backend()) if chunk is None else chunk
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
        PYTHONPATH=str(harness.ROOT),
    )
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    times = json.loads([s for s in proc.stdout.splitlines() if s.startswith("RESULT")][-1][6:])
    return {d: dict(seconds=t, throughput=16 * steps / t, speedup=times["1"] / t) for d, t in times.items()}


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "sweep.json", quick="a 16^2 grid, 2 members, 4 steps, 1 round")
    parser.add_argument("--sharded", action="store_true", help="add the host-device sharding table (a subprocess)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--memory-only", action="store_true", help="only the sweep_memory table (written to sweep_memory.json)")
    parser.add_argument("--grids", type=int, nargs="*", help="only these grid sizes of the sweep-versus-loop table (64, 256)")
    parser.add_argument(
        "--chunks", action="store_true", help="only the scan of chunk sizes behind the default (writes sweep_chunks.json)"
    )
    args = parser.parse_args(argv)
    if args.chunks and pathlib.Path(args.out).name == "sweep.json":
        args.out = str(harness.beside(args.out, "sweep_chunks.json"))
    if args.quick:
        args.repeats = 1
    with harness.precision(True):
        if args.chunks:
            return chunk_scan_table(args.quick, args.repeats, args.out)
        return tables(args)


def tables(args) -> dict:
    """The sweep-versus-loop rows, the energy alarm's cost, the memory check (and the sharding table): printed and written."""
    load = [os.getloadavg()[0]]
    plan = [(16, 4)] if args.quick else [(64, 1000), (256, 100)]  # about 0.1 s per member and call
    batches = (2,) if args.quick else (2, 8, 32)
    plan = [(n, steps) for n, steps in plan if not args.grids or n in args.grids]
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
            harness.write_json(args.out, dict(dtype="float64", sweeps=sweeps, partial=True), indent=2)
    print("per member: best wall ms of the rounds after compilation (slowest / fastest round); sweep = chunk=None [its chunk]")
    print(
        f"{'grid':>5} {'members':>7} {'loop':>14} {'sweep':>18} {'chunk=1':>14} {'one vmap':>14} "
        f"{'loop/sweep':>10} {'cpu':>5} {'rounds':>6}"
    )
    for r in sweeps:
        cell = {k: f"{1e3 * r['per_member_s'][k]:7.2f} ({r['times'][k]['spread']:4.2f})" for k in r["times"]}
        chosen = f"{cell['sweep']} [{r['auto_chunk']}]"
        print(
            f"{r['grid']:5d} {r['members']:7d} {cell['loop']:>14} {chosen:>18} "
            f"{cell['chunk=1']:>14} {cell['one vmap']:>14} {r['loop_over_sweep']:10.2f} {r['loop_over_sweep_cpu']:5.2f} "
            f"{r['loop_over_sweep_rounds']:6.2f}"
        )
    every_table = not args.grids  # --grids: only those rows of the sweep-versus-loop table
    energies = [energy_cost(16 if args.quick else 64, 2 if args.quick else 4, 4 if args.quick else 100, args.repeats)]
    energies = energies if every_table and not args.memory_only else []
    for r in energies:
        print(f"\nenergy alarm at every save ({r['grid']}^2, {r['members']} members, {r['steps']} steps): ms per member")
        for k, v in r["per_member_s"].items():
            print(f"  {k:>24}: {1e3 * v:8.2f} ({r['times'][k]['spread']:4.2f})")
        print(
            f"  per save: alarm's energies in the sweep {1e6 * r['alarm_cost_per_save_s']:.1f} us, a save of simulate "
            f"{1e6 * r['simulate_save_cost_per_save_s']:.1f} us; a step {1e6 * r['step_s']:.1f} us"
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
        if every_table and not (args.quick and b > 4)
    ]
    print(f"\n{'batch':>5} {'save':>5} {'saves':>5} {'chunk':>5} {'estimate MiB':>12} {'XLA buffers MiB':>15} {'est/XLA':>7}")
    for r in memory:
        print(
            f"{r['batch']:5d} {r['save']:>5} {r['steps'] // r['save_every'] + 1:5d} {r['chunk']:5d} "
            f"{r['estimate_bytes'] / 2**20:12.2f} {r['measured_bytes'] / 2**20:15.2f} {r['ratio']:7.2f}"
        )
    out = dict(dtype="float64", sweeps=sweeps, energy_alarm=energies, memory=memory)
    if args.memory_only:
        return harness.write_json(harness.beside(args.out, "sweep_memory.json"), dict(dtype="float64", memory=memory), indent=2)
    if args.sharded:
        out["sharded"] = shard = sharded(steps, dt)
        print(f"\n{'host devices':>12} {'runs*steps/s':>13} {'speedup':>8}   (16 horizons, chunk=1)")
        for d, r in shard.items():
            print(f"{d:>12} {r['throughput']:13.1f} {r['speedup']:8.2f}")
    load.append(os.getloadavg()[0])
    out["load_average_1min"] = dict(start=load[0], end=load[1], cores=os.cpu_count())
    written = harness.write_json(args.out, out, indent=2)
    print(f"\nwrote {args.out}; load average {load[0]:.1f} -> {load[1]:.1f} on {os.cpu_count()} cores")
    return written


if __name__ == "__main__":
    main()
