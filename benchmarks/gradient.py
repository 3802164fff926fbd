"""Cost of gradients through ``simulate`` relative to one forward run.

Scene: periodic 256^2 grid, m = 3, exponential potential, linear J, float32, a smooth
standing wave, ``dt = 0.5 stable_time_step()``. Loss: ``sum(u_final^2)``. Parameters:
``theta = (fp0, finf, density)``. Compared with one forward run:

* reverse mode, ``jax.grad`` with respect to ``theta`` (``simulate`` checkpoints each save
  chunk, so ``save_every`` sets the memory: a few chunk carries plus the steps of one chunk),
  with ``adjoint="autodiff"`` (JAX's transpose of the force) and ``adjoint="symmetric"``
  (the force's cotangent as a forward-mode product, :mod:`peridax.integrate._adjoint`);
* forward mode, ``jax.jacfwd`` (three tangents, one pass, nothing stored).

Memory is XLA's estimate for the compiled function (arguments + outputs + temporaries);
times are the best wall and CPU times of three calls (one at 10^4 steps) after compilation.

    python benchmarks/gradient.py               # 10^3 steps (~3 min on 2 idle cores)
    python benchmarks/gradient.py --steps 1000 10000   # ~10 min
    python benchmarks/gradient.py --kernels-only       # the force's derivatives alone (~1 min)
"""

from __future__ import annotations

import pathlib

import equinox as eqx
import harness
import jax
import jax.numpy as jnp
import numpy as np
from harness import compiled, interleaved

import peridax as pdx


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

    ``vjp_*``: the cotangent for ``(fp0, finf, u)`` by JAX's rule and by ``adjoint="symmetric"``'s;
    ``jvp_P``: forward mode with ``P`` tangents in ``u`` (vmapped, as ``jax.jacfwd`` does).
    """
    from peridax.integrate._adjoint import symmetric_force

    lam = jnp.asarray(np.random.default_rng(1).normal(size=u0.shape), u0.dtype)
    u = 3 * u0
    path = lambda m: (m.material.potential.fp0, m.material.potential.finf)  # noqa: E731
    p0 = path(model)
    force = lambda p, u: eqx.tree_at(path, model, p).force(u)  # noqa: E731
    fns = {
        "force": force,
        "vjp_autodiff": lambda p, u: jax.vjp(force, p, u)[1](lam),
        "vjp_symmetric": lambda p, u: jax.vjp(lambda p, u: symmetric_force((eqx.tree_at(path, model, p), u)), p, u)[1](lam),
    }
    for tangents in (1, 2, 3):
        fns[f"jvp_{tangents}"] = lambda p, u, P=tangents: jax.vmap(lambda d: jax.jvp(lambda u: force(p, u), (u,), (d,))[1])(
            jnp.stack([lam] * P)
        )
    fns = {k: jax.jit(f, compiler_options=pdx.compiler_options()) for k, f in fns.items()}
    times = interleaved({k: lambda f=f: jax.block_until_ready(f(p0, u)) for k, f in fns.items()}, seconds=0.0, min_rounds=repeat)
    best = {k: t["wall_s"] for k, t in times.items()}
    return {"seconds": best, "over_force": {k: t / best["force"] for k, t in best.items()}}


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "gradient.json", markdown=True)
    parser.add_argument("--steps", type=int, nargs="*", default=[1000])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument(
        "--kernels-only", action="store_true", help="measure the force's derivatives only (kept beside the stored rows)"
    )
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(harness.read_json(args.out)))
        return {}
    model, u0, theta, dt = scene(args.n)
    kernels = kernel_costs(model, u0)
    print("one force call and its derivatives, x force: " + ", ".join(f"{k} {v:.2f}" for k, v in kernels["over_force"].items()))
    if args.kernels_only:
        rows = harness.read_json(args.out)["rows"] if pathlib.Path(args.out).exists() else []
        return _write(args.out, rows, kernels)
    rows = []
    print(f"{'steps':>6} {'save_every':>10} {'mode':>14} | wall s   cpu s  x forward (wall, cpu) | XLA MB | compile s")
    for steps in args.steps:
        for save_every in sorted({min(100, steps), steps}) if steps <= 1000 else [100]:  # one 10^4-step chunk: > 2 GB
            loss = loss_fn(model, u0, dt, steps, save_every)
            modes = (
                ("forward", loss),
                ("grad", jax.grad(loss)),
                ("grad_symmetric", jax.grad(loss_fn(model, u0, dt, steps, save_every, "symmetric"))),
                ("jacfwd", jax.jacfwd(loss)),
            )
            base = None
            for mode, fn in modes:
                executable, compile_s, memory = compiled(fn, theta)
                t = interleaved(
                    {"run": lambda: jax.block_until_ready(executable(theta))},  # noqa: B023 (called within this iteration)
                    seconds=0.0,
                    min_rounds=3 if steps <= 1000 else 1,
                )["run"]
                base = base or t
                row = {
                    "n": args.n,
                    "steps": steps,
                    "save_every": save_every,
                    "mode": mode,
                    "compile_s": compile_s,
                    "xla_bytes": memory,
                    **t,
                    "over_forward_wall": t["wall_s"] / base["wall_s"],
                    "over_forward_cpu": t["cpu_s"] / base["cpu_s"],
                }
                rows.append(row)
                _write(args.out, rows, kernels)
                print(
                    f"{steps:6d} {save_every:10d} {mode:>14} | {t['wall_s']:6.2f} {t['cpu_s']:7.2f}  {row['over_forward_wall']:6.2f} {row['over_forward_cpu']:6.2f}"
                    f"          | {(memory or 0) / 2**20:6.0f} | {compile_s:6.1f}",
                    flush=True,
                )
    return _write(args.out, rows, kernels)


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
            f"{r['compile_s']:.1f}",
        ]
        for r in out["rows"]
    ]
    kernels = ", ".join(f"{k} {v:.2f}" for k, v in out["kernels"]["over_force"].items())
    return harness.markdown_table(header, rows) + f"\n\nOne force call and its derivatives, relative to the force: {kernels}."


def _write(path, rows, kernels) -> dict:
    """Written after every row, so that a long sweep keeps what it measured."""
    return harness.write_json(path, {"kernels": kernels, "rows": rows})


if __name__ == "__main__":
    main()
