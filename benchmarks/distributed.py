"""One run split over 1, 2 and 4 processes (``python -m peridax.batch``, ``jax.distributed``, Gloo on CPU).

``simulate_decomposed`` of a standing wave (periodic, float32, m = 3), one CPU device per
process, started by the launcher. Weak scaling: the grid grows with the process count
(``base * P`` rows of ``base`` nodes: the same slab per process); strong scaling: one grid
(``strong x strong``) cut into ``P`` slabs. Each run is compiled and run once, then timed
(best of ``--repeats`` calls, wall clock, between barriers); process 0 writes the times.
The launcher binds each process to its own block of the host's cores (``--bind cores``; with
more processes than cores, one core each in turn); ``--bind cores none`` runs every row both
ways, one after the other. On a machine with fewer free cores than processes the processes take
turns, and the table says what the halo exchange and the sharing cost, not what a cluster would give.

    python -m benchmarks distributed                     # P = 1, 2, 4; ~3 min on 2 shared cores
    python -m benchmarks distributed --quick             # P = 1 on 16^2, 5 steps (one launched process)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import harness
from benchmarks.harness import markdown_table, read_json, write_json

ROOT = harness.ROOT


def worker(nx: int, ny: int, steps: int, repeats: int, out: str) -> None:
    """In every process of a launched run: the decomposed run, compiled, then timed; process 0 writes."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.experimental import multihost_utils

    import peridax as pdx

    h = 1.0 / ny
    grid = pdx.Grid((nx, ny), h, "periodic")
    model = pdx.Model(pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Constant(), horizon=3 * h), grid)
    x = grid.coordinates()
    u0 = (1e-3 * jnp.sin(2 * np.pi * x[..., 0] * ny / nx) * jnp.cos(2 * np.pi * x[..., 1])).astype(jnp.float32)
    v0 = jnp.zeros_like(u0)
    dt = 0.5 * float(model.stable_time_step())

    def run():
        return pdx.batch.simulate_decomposed(model, u0, v0, dt=dt, steps=steps, save_every=steps, save="norm")

    t0 = time.perf_counter()
    jax.block_until_ready(run())
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        multihost_utils.sync_global_devices("peridax-benchmark")
        t0 = time.perf_counter()
        sol = jax.block_until_ready(run())
        best = min(best, time.perf_counter() - t0)
    if jax.process_index() == 0:
        bonds = len(model.offsets) * nx * ny * steps
        result = {"first_call_s": first, "wall_s": best, "bond_updates_per_s": bonds / best, "K": len(model.offsets)}
        result["norm_end"] = float(np.asarray(sol.observed)[-1])
        Path(out).write_text(json.dumps(result))


def launched(processes: int, nx: int, ny: int, bind: str, args) -> dict:
    """One launched run of ``processes`` processes (the launcher's ``--bind``); its times (or why it was skipped)."""
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result.json"
        command = [sys.executable, "-m", "peridax.batch", "--processes", str(processes), "--timeout", str(args.timeout)]
        command += ["--bind", bind]
        command += ["--", __file__, "--worker", str(nx), str(ny), "--steps", str(args.steps), "--repeats", str(args.repeats)]
        command += ["--result", str(result)]
        env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
        t0 = time.perf_counter()
        row = {"processes": processes, "bind": bind, "nx": nx, "ny": ny, "steps": args.steps}
        try:
            proc = subprocess.run(command, env=env, capture_output=True, text=True, timeout=args.timeout + 60)
        except subprocess.TimeoutExpired:
            return {**row, "skipped": f"the launcher did not return within {args.timeout + 60} s"}
        row["launch_to_exit_s"] = time.perf_counter() - t0
        if proc.returncode or not result.exists():
            return {**row, "skipped": f"rc {proc.returncode}: {proc.stderr[-1500:]}"}
        return {**row, **json.loads(result.read_text())}


def main(argv=None) -> dict:
    p = harness.parser(__doc__, "distributed.json", markdown=True, quick="one process on 16^2, 5 steps, 1 repeat")
    p.add_argument("--processes", type=int, nargs="*", default=[1, 2, 4])
    p.add_argument("--base", type=int, default=128, help="weak scaling: base * P rows of base nodes")
    p.add_argument("--strong", type=int, default=256, help="strong scaling: a strong x strong grid")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--timeout", type=float, default=300.0, help="seconds per launched run")
    p.add_argument(
        "--bind",
        nargs="+",
        choices=("cores", "none"),
        default=["cores"],
        help="the launcher's core binding; several: each run with each, in turn",
    )
    p.add_argument("--worker", type=int, nargs=2, help=argparse.SUPPRESS)
    p.add_argument("--result", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.quick:
        args.processes, args.base, args.strong, args.steps, args.repeats = [1], 16, 16, 5, 1
    if args.worker:
        worker(*args.worker, args.steps, args.repeats, args.result)
        return {}
    if args.markdown:
        print(markdown(read_json(args.out)))
        return {}
    rows = []
    for scaling in ("weak", "strong"):
        for n in args.processes:
            nx, ny = (args.base * n, args.base) if scaling == "weak" else (args.strong, args.strong)
            for bind in args.bind:
                rows.append({"scaling": scaling, **launched(n, nx, ny, bind, args)})
                print(json.dumps(rows[-1]), flush=True)
    out = write_json(args.out, {"rows": rows, "cpu_devices_per_process": 1, "collectives": "gloo"})
    print(markdown(out))
    return out


def markdown(out: dict) -> str:
    """Weak and strong scaling: time per step, rate, and the efficiency against one process."""
    rows = []
    for r in out["rows"]:
        bind = r.get("bind", "none")  # files from before the launcher bound its processes
        if "skipped" in r:
            rows.append([r["scaling"], r["processes"], bind, f"{r['nx']} x {r['ny']}", "skipped", "", "", ""])
            continue
        one = next(
            o
            for o in out["rows"]
            if o["scaling"] == r["scaling"] and o["processes"] == 1 and o.get("bind", "none") == bind and "wall_s" in o
        )
        # weak: the same work per process, so ideal is the same time; strong: ideal is 1/P of the time
        ideal = one["wall_s"] if r["scaling"] == "weak" else one["wall_s"] / r["processes"]
        rows.append(
            [
                r["scaling"],
                r["processes"],
                bind,
                f"{r['nx']} x {r['ny']}",
                f"{r['wall_s'] / r['steps'] * 1e3:.2f}",
                f"{r['bond_updates_per_s'] / 1e9:.3f}",
                f"{ideal / r['wall_s']:.2f}",
                f"{r['first_call_s']:.1f}",
            ]
        )
    header = ["scaling", "processes", "bind", "grid", "ms / step", "G bond-updates/s", "efficiency", "first call (compile) s"]
    return markdown_table(header, rows)


if __name__ == "__main__":
    main()
