"""Benchmark: time and iterations of calibrations, and the cost of one gradient through a long simulation.

    python -m benchmarks calibrate [--steps 10000] [--sizes 128 256] [--reverse-steps N] [--quick]

1. Calibration (float64): continuum and discrete (m = 3, partial areas), closed
   form (G, c_s, G_c) and L-BFGS (dispersion curve + free Bernstein J), first
   call (compilation included) and warm call (median of 5).
2. One derivative of a pulse arrival time with respect to ``log fp0`` through
   ``simulate`` (float32, ``save_every = 100``): forward mode (``jax.jvp``) and
   reverse mode (``jax.grad`` through ``simulate``'s checkpointed save chunks),
   each in its own process: compile time, run time, XLA's temporary buffer size
   for the compiled program and the process's peak resident memory; the ratio
   is to a plain forward simulation (no derivative) measured the same way.

Writes ``benchmarks/results/calibrate.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

from benchmarks import harness


def _timed(fn, repeats=5):
    start = time.perf_counter()
    first = fn()
    first_s = time.perf_counter() - start
    warm = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        warm.append(time.perf_counter() - start)
    return first, first_s, statistics.median(warm)


def calibration_timings(quick: bool = False) -> list[dict]:
    """Each calibration case's first and warm (median of 5) call; ``quick``: the closed forms only, one warm call."""
    import numpy as np

    import peridax as pdx

    eps = 2e-3
    true = pdx.Material(pdx.Arctan(3e10, 50.0), pdx.Bernstein([1.0, 0.6, 0.3]), horizon=eps, density=2500.0)
    classic = dict(
        shear_modulus=float(true.shear_modulus),
        wave_speed=float(true.wave_speed),
        energy_release_rate=float(true.energy_release_rate),
    )
    k = np.linspace(0.5, 8.0, 8) / eps
    grid = pdx.Grid((128, 128), eps / 3)
    disc_true = pdx.Model(true, grid)
    disc_classic = dict(
        shear_modulus=float(disc_true.shear_modulus),
        wave_speed=float((disc_true.shear_modulus / 2500.0) ** 0.5),
        energy_release_rate=float(disc_true.energy_release_rate),
    )
    w_cont = np.asarray(true.dispersion(k))
    w_disc = np.asarray(disc_true.angular_frequency(np.stack([k, 0 * k], -1)))
    shape = dict(potential="arctan", influence=pdx.Bernstein([1.0, 1.0, 1.0]), free=("fp0", "finf", "influence"))
    cases = {
        "continuum, closed form": lambda: pdx.calibrate(**classic, horizon=eps, potential="arctan"),
        "continuum, L-BFGS (dispersion, free J)": lambda: pdx.calibrate(**classic, dispersion=(k, w_cont), horizon=eps, **shape),
        "discrete 128^2 m=3, closed form": lambda: pdx.calibrate(**classic, horizon=eps, potential="arctan", grid=grid),
        "discrete 128^2 m=3, L-BFGS (dispersion, free J)": lambda: pdx.calibrate(
            **disc_classic, dispersion=(k, w_disc), horizon=eps, grid=grid, **shape
        ),
    }
    rows = []
    for name, fn in cases.items():
        if quick and "L-BFGS" in name:
            continue
        fit, first, warm = _timed(fn, 1 if quick else 5)
        rows.append(
            dict(
                case=name,
                converged=fit.converged,
                iterations=fit.iterations,
                max_residual=fit.max_residual,
                first_call_s=first,
                warm_call_s=warm,
                rank=fit.identifiability.rank,
            )
        )
    return rows


def gradient_case(n: int, steps: int, mode: str) -> dict:
    """One derivative of the arrival time w.r.t. log fp0 on an n x n periodic grid (run in a fresh process)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import peridax as pdx

    h = 1.0 / n
    mat = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * h, density=1.0)
    model = pdx.Model(mat, pdx.Grid((n, n), h))
    dt = 0.5 * float(model.stable_time_step())
    setup = dict(source=0.25, sensor=0.75, width=0.05, dt=dt, steps=steps, save_every=100)

    def arrival(log_fp0):
        m = eqx.tree_at(lambda m: m.material.potential.fp0, model, jnp.exp(log_fp0))
        return pdx.calibration.arrival_time(m, **setup)

    fns = {
        "simulate": arrival,
        "forward (jvp)": lambda p: jax.jvp(arrival, (p,), (jnp.ones_like(p),)),
        "reverse (grad)": jax.grad(arrival),
    }
    p = jnp.asarray(0.0, jnp.float32)
    start = time.perf_counter()
    compiled = jax.jit(fns[mode]).lower(p).compile()
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    jax.block_until_ready(compiled(p))
    run_s = time.perf_counter() - start
    mem = compiled.memory_analysis()
    temp = None if mem is None else int(mem.temp_size_in_bytes)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return dict(n=n, steps=steps, mode=mode, compile_s=compile_s, run_s=run_s, xla_temp_bytes=temp, peak_rss_bytes=rss)


def _case(n, steps, mode, in_process: bool = False) -> dict:
    """:func:`gradient_case` in a fresh process (its peak resident memory its own), or here with ``in_process``."""
    if in_process:
        row = gradient_case(n, steps, mode)
    else:
        cmd = [sys.executable, "-m", "benchmarks", "calibrate", "--gradient-case", str(n), str(steps), mode]
        run = subprocess.run(cmd, capture_output=True, text=True, check=True, env=os.environ, cwd=harness.ROOT)
        row = json.loads(run.stdout.strip().splitlines()[-1])
    print(f"  {n}^2 {steps} steps {mode}: {row['run_s']:.1f} s", flush=True)
    return row


def gradient_costs(sizes, steps, reverse_steps, in_process: bool = False) -> list[dict]:
    """Each mode at ``steps`` (reverse mode at ``reverse_steps``), with the simulate reference at the same step count."""
    rows = []
    for n in sizes:
        counts = sorted({steps, reverse_steps})
        base = {s: _case(n, s, "simulate", in_process) for s in counts}
        modes = [("forward (jvp)", steps), ("reverse (grad)", reverse_steps)]
        group = list(base.values()) + [_case(n, s, mode, in_process) for mode, s in modes]
        for row in group:
            row["run_vs_simulate"] = row["run_s"] / base[row["steps"]]["run_s"]
        rows += group
    return rows


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "calibrate.json", quick="the closed forms; a 16^2 gradient of 200 steps, in this process")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[128, 256])
    parser.add_argument("--reverse-steps", type=int, default=None, help="steps for the reverse-mode case (default: --steps)")
    parser.add_argument("--gradient-case", nargs=3, metavar=("N", "STEPS", "MODE"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.gradient_case:
        n, steps, mode = args.gradient_case
        row = gradient_case(int(n), int(steps), mode)
        print(json.dumps(row))
        return row
    if args.quick:
        args.sizes, args.steps, args.reverse_steps = [16], 200, 200
    print("calibration (float64):")
    with harness.precision(True):
        calib = calibration_timings(args.quick)
    print(f"{'case':<48}{'iters':>6}{'max resid':>11}{'first (s)':>11}{'warm (s)':>10}")
    for r in calib:
        print(f"{r['case']:<48}{r['iterations']:>6}{r['max_residual']:>11.1e}{r['first_call_s']:>11.2f}{r['warm_call_s']:>10.3f}")
    print(f"gradient of a pulse arrival time through simulate, {args.steps} steps (float32):")
    grads = gradient_costs(args.sizes, args.steps, args.reverse_steps or args.steps, in_process=args.quick)
    print(
        f"{'grid':>6} {'steps':>6} {'mode':<16}{'compile (s)':>12}{'run (s)':>10}{'x simulate':>11}{'XLA temp (MB)':>14}{'peak RSS (MB)':>14}"
    )
    for r in grads:
        temp = float("nan") if r["xla_temp_bytes"] is None else r["xla_temp_bytes"] / 2**20
        print(
            f"{r['n']:>4}^2 {r['steps']:>6} {r['mode']:<16}{r['compile_s']:>12.1f}{r['run_s']:>10.1f}{r['run_vs_simulate']:>11.2f}{temp:>14.1f}{r['peak_rss_bytes'] / 2**20:>14.0f}"
        )
    out = harness.write_json(args.out, dict(calibration=calib, gradient=grads), indent=2)
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
