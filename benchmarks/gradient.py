"""Cost of gradients through ``simulate`` relative to one forward run.

Scene: periodic 256^2 grid, m = 3, exponential potential, linear J, float32, a smooth
standing wave, ``dt = 0.5 stable_time_step()``. Loss: ``sum(u_final^2)``. Parameters:
``theta = (fp0, finf, density)``. Compared with one forward run:

* reverse mode, ``jax.grad`` with respect to ``theta``: ``adjoint="autodiff"`` (JAX's transpose
  of the force; ``simulate`` checkpoints each save chunk), ``adjoint="symmetric"`` (the force's
  cotangent as a forward-mode product, :mod:`peridax.integrate._adjoint`) and
  ``adjoint="reversible"`` (Verlet stepped back from each save, one packed pass of the force
  and its Jacobian product per step back, :mod:`peridax.integrate._reversible`);
* forward mode, ``jax.jacfwd`` (three tangents, one pass, nothing stored): ``adjoint="autodiff"``
  and ``adjoint="fused"`` (the force's JVP rule packs two tangents per bond pass,
  :mod:`peridax.integrate._fused`).

Memory: XLA's estimate for the compiled function (arguments + outputs + temporaries) and, with
``--rss`` (default), the peak resident memory of a child process that compiles and runs that mode
alone (``resource.getrusage``; a child that only builds the scene gives the baseline).
Times are the best wall and CPU times of three calls (one at 10^4 steps) after compilation,
the modes of one row group taking turns.

The force's own derivatives (``--kernels-only``, ``"kernels"``): its VJP, the force and a Jacobian
product as two fields, and forward mode with 1 to 3 tangents, against one force call (files
before this script ran on the public API alone also hold the library's internal packed kernels:
``vjp_symmetric``, ``force_and_product``, ``jvp_fused_P``).

    python -m benchmarks gradient               # 10^3 steps (~3 min on 2 idle cores)
    python -m benchmarks gradient --steps 10000 # ~10 min
    python -m benchmarks gradient --kernels-only       # the force's derivatives alone (~1 min)
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness
from benchmarks.harness import compiled, interleaved


def scene(n: int = 256):
    h = 1.0 / n
    model = pdx.Model(pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * h), pdx.Grid((n, n), h, "periodic"))
    x = (np.arange(n) + 0.5) * h
    u0 = jnp.asarray(0.01 * np.sin(2 * np.pi * x)[:, None] * np.sin(2 * np.pi * x)[None, :], jnp.float32)
    theta = jnp.asarray([1.0, 0.05, 1.0], jnp.float32)
    return model, u0, theta, 0.5 * float(model.stable_time_step())


def loss_fn(model, u0, dt, steps, save_every, adjoint="autodiff"):
    def loss(theta):
        mo = eqx.tree_at(lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density), model, tuple(theta))
        sol = pdx.simulate(
            mo,
            u0,
            jnp.zeros_like(u0),
            dt=dt,
            steps=steps,
            save_every=save_every,
            allow_unstable=True,
            throw=False,
            adjoint=adjoint,
        )
        return jnp.sum(sol.u[-1] ** 2)

    return loss


def kernel_costs(model, u0, repeat: int = 30) -> dict:
    """Wall time of one force call and of its derivatives (best of ``repeat``, interleaved), relative to the force.

    ``vjp_autodiff``: the cotangent for ``(fp0, finf, u)`` by JAX's rule; ``force_and_product_2fields``:
    ``F`` and ``J lam`` as two real fields (what a step back of ``adjoint="reversible"`` needs);
    ``jvp_P``: forward mode with ``P`` tangents in ``u`` (vmapped, as ``jax.jacfwd`` does).
    """
    lam = jnp.asarray(np.random.default_rng(1).normal(size=u0.shape), u0.dtype)
    u = 3 * u0
    path = lambda m: (m.material.potential.fp0, m.material.potential.finf)  # noqa: E731
    p0 = path(model)
    force = lambda p, u: eqx.tree_at(path, model, p).force(u)  # noqa: E731
    fns = {
        "force": force,
        "vjp_autodiff": lambda p, u: jax.vjp(force, p, u)[1](lam),
    }
    fns["force_and_product_2fields"] = lambda p, u: (force(p, u), jax.jvp(lambda u: force(p, u), (u,), (lam,))[1])
    for tangents in (1, 2, 3):
        fns[f"jvp_{tangents}"] = lambda p, u, P=tangents: jax.vmap(lambda d: jax.jvp(lambda u: force(p, u), (u,), (d,)))(
            jnp.stack([lam] * P)
        )
    fns = {k: jax.jit(f, compiler_options=pdx.compiler_options()) for k, f in fns.items()}
    times = interleaved({k: lambda f=f: jax.block_until_ready(f(p0, u)) for k, f in fns.items()}, seconds=0.0, min_rounds=repeat)
    best = {k: t["wall_s"] for k, t in times.items()}
    return {"seconds": best, "over_force": {k: t / best["force"] for k, t in best.items()}}


MODES = ("forward", "grad", "grad_symmetric", "grad_reversible", "jacfwd", "jacfwd_fused")


def mode_function(mode: str, model, u0, dt, steps: int, save_every: int):
    """The function of ``theta`` that ``mode`` times: the loss, its gradient or its forward-mode Jacobian."""
    if mode == "forward":
        return loss_fn(model, u0, dt, steps, save_every)
    kind, _, adjoint = mode.partition("_")
    adjoint = {"": "autodiff", "symmetric": "symmetric", "reversible": "reversible", "fused": "fused"}[adjoint]
    transform = jax.grad if kind == "grad" else jax.jacfwd
    return transform(loss_fn(model, u0, dt, steps, save_every, adjoint))


def child(mode: str, n: int, steps: int, save_every: int, warm: bool) -> dict:
    """Compile and run one mode in this (child) process: times of the run, XLA's estimate, peak resident memory."""
    import time

    model, u0, theta, dt = scene(n)
    if mode == "baseline":  # the scene alone: what every child holds before compiling
        return {"peak_rss_bytes": harness.peak_rss_bytes()}
    executable, compile_s, memory = compiled(mode_function(mode, model, u0, dt, steps, save_every), theta)
    if warm:
        jax.block_until_ready(executable(theta))
    t0, c0 = time.perf_counter(), time.process_time()
    value = jax.block_until_ready(executable(theta))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "compile_s": compile_s,
        "xla_bytes": memory,
        "peak_rss_bytes": harness.peak_rss_bytes(),
        "value": np.asarray(value).tolist(),
    }


IN_PROCESS = [False]  # --quick: the children's work done in this process (no peak memory of their own)


def run_child(mode: str, n: int, steps: int, save_every: int, warm: bool) -> dict:
    """:func:`child` in a fresh Python process (so that its peak resident memory is the mode's own)."""
    if IN_PROCESS[0]:
        return child(mode, n, steps, save_every, warm)
    command = [sys.executable, "-m", "benchmarks", "gradient", "--child", mode, "--n", str(n), "--steps", str(steps)]
    command += ["--save-every", str(save_every)]
    out = subprocess.run(command + (["--warm"] if warm else []), capture_output=True, text=True, check=False, cwd=harness.ROOT)
    if out.returncode != 0:
        raise RuntimeError(f"gradient --child {mode} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(n: int, steps: int, modes: list) -> list:
    """One row per mode at ``steps`` (saves every 100 steps), each call a child process, the modes taking turns."""
    save_every = min(100, steps)
    results: dict = {}

    def call(mode):
        out = run_child(mode, n, steps, save_every, steps <= 1000)
        old = results.get(mode, out)
        results[mode] = out | {"peak_rss_bytes": max(out["peak_rss_bytes"], old["peak_rss_bytes"])}
        return out["wall_s"], out["cpu_s"]

    best = interleaved(
        {m: (lambda m=m: call(m)) for m in modes},
        seconds=0.0,
        min_rounds=3 if steps <= 1000 else 1,
        warm_up=False,
        self_timed=True,
    )
    rows = []
    for m in modes:
        t, r = best[m], results[m]
        row = {
            "n": n,
            "steps": steps,
            "save_every": save_every,
            "mode": m,
            "compile_s": r["compile_s"],
            "xla_bytes": r["xla_bytes"],
            "peak_rss_bytes": r["peak_rss_bytes"],
            **t,
            "over_forward_wall": t["wall_s"] / best["forward"]["wall_s"],
            "over_forward_cpu": t["cpu_s"] / best["forward"]["cpu_s"],
            "value": r["value"],
        }
        rows.append(row)
        print(
            f"{steps:6d} {save_every:10d} {m:>16} | {t['wall_s']:6.2f} {t['cpu_s']:7.2f}  {row['over_forward_wall']:6.2f} {row['over_forward_cpu']:6.2f}"
            f"          | {(r['xla_bytes'] or 0) / 2**20:6.0f} | {r['peak_rss_bytes'] / 2**20:6.0f} | {r['compile_s']:6.1f}",
            flush=True,
        )
    return rows


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "gradient.json", markdown=True, quick="16^2, 10 steps, forward and grad, in this process")
    parser.add_argument("--steps", type=int, nargs="*", default=[1000])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--modes", nargs="*", default=list(MODES), choices=MODES)
    parser.add_argument(
        "--kernels-only", action="store_true", help="measure the force's derivatives only (kept beside the stored rows)"
    )
    parser.add_argument("--child", choices=("baseline",) + MODES, help=argparse.SUPPRESS)
    parser.add_argument("--save-every", type=int, default=100, help=argparse.SUPPRESS)
    parser.add_argument("--warm", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--note", default="", help="a remark stored in the JSON (the machine's load, for example)")
    args = parser.parse_args(argv)
    if args.quick:
        args.n, args.steps, args.modes = 16, [10], ["forward", "grad"]
    IN_PROCESS[0] = args.quick
    if args.child:
        row = child(args.child, args.n, args.steps[0], args.save_every, args.warm)
        print(json.dumps(row))
        return row
    if args.markdown:
        print(markdown(harness.read_json(args.out)))
        return {}
    model, u0, theta, dt = scene(args.n)
    kernels = kernel_costs(model, u0, 2 if args.quick else 30)
    print("one force call and its derivatives, x force: " + ", ".join(f"{k} {v:.2f}" for k, v in kernels["over_force"].items()))
    if args.kernels_only:
        old = harness.read_json(args.out) if pathlib.Path(args.out).exists() else {}
        return _write(args.out, old.get("rows", []), kernels, old.get("baseline_rss_bytes"), old.get("note", ""))
    baseline = run_child("baseline", args.n, 1, 1, False)["peak_rss_bytes"]
    rows: list = []
    print(f"{'steps':>6} {'save_every':>10} {'mode':>16} | wall s   cpu s  x forward (wall, cpu) | XLA MB | RSS MB | compile s")
    for steps in args.steps:
        rows += measure(args.n, steps, ["forward"] + [m for m in args.modes if m != "forward"])
        _write(args.out, rows, kernels, baseline, args.note)
    return _write(args.out, rows, kernels, baseline, args.note)


def markdown(out: dict) -> str:
    """docs/speed.md's table of a results file."""
    header = [
        "steps",
        "save_every",
        "mode",
        "wall s",
        "CPU s",
        "× forward (CPU)",
        "× forward (wall)",
        "XLA memory MB",
        "peak RSS MB",
        "compile s",
    ]
    rows = [
        [
            r["steps"],
            r["save_every"],
            r["mode"],
            f"{r['wall_s']:.2f}",
            f"{r['cpu_s']:.2f}",
            f"{r['over_forward_cpu']:.2f}",
            f"{r['over_forward_wall']:.2f}",
            f"{(r['xla_bytes'] or 0) / 2**20:.0f}",
            f"{r['peak_rss_bytes'] / 2**20:.0f}" if "peak_rss_bytes" in r else "",
            f"{r['compile_s']:.1f}",
        ]
        for r in out["rows"]
    ]
    kernels = ", ".join(f"{k} {v:.2f}" for k, v in out["kernels"]["over_force"].items())
    baseline = out.get("baseline_rss_bytes")
    notes = f"\n\nOne force call and its derivatives, relative to the force: {kernels}."
    if baseline:
        notes += f" Peak RSS of a child that only builds the scene: {baseline / 2**20:.0f} MB."
    return harness.markdown_table(header, rows) + notes


def _write(path, rows, kernels, baseline_rss, note) -> dict:
    """Written after every group of rows, so that a long sweep keeps what it measured."""
    return harness.write_json(path, {"note": note, "kernels": kernels, "baseline_rss_bytes": baseline_rss, "rows": rows})


if __name__ == "__main__":
    main()
