"""``pdx.simulate(...)`` against a user's ``jax.jit`` of it, with and without peridax's compile options.

At top level peridax's entry points compile for 512-bit CPU vectors (``peridax/_compile.py``);
inside a user's ``jax.jit`` they compile with the user's options (and peridax warns). This
script times, in turns, a whole run (``steps`` steps of a periodic standing wave) called
three ways: ``pdx.simulate`` itself, ``jax.jit`` of a function of ``(model, u0, v0)`` that
calls it, and the same ``jax.jit`` with ``compiler_options=pdx.compiler_options()``; and
reports each against the plain call.

    python -m benchmarks jit_styles      # ~1 min on 2 idle cores; writes benchmarks/results/jit_styles.json
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness
from benchmarks.harness import interleaved, markdown_table, write_json
from benchmarks.harness import parser as harness_parser


def run_styles(n: int, m: int, steps: int, dtype, seconds: float = 4.0) -> dict:
    h = 1.0 / n
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Constant(), horizon=m * h, density=1.0)
    model = pdx.Model(mat, pdx.Grid((n, n), h, boundary="periodic"))
    x = model.grid.coordinates().astype(dtype)
    u0 = (1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) * jnp.sin(2 * jnp.pi * x[..., 1])).astype(dtype)
    v0 = jnp.zeros_like(u0)
    dt = 0.5 * float(model.stable_time_step())

    def run(model, u0, v0):
        return pdx.simulate(model, u0, v0, dt=dt, steps=steps, save_every=steps).u

    user_jit, user_wide = jax.jit(run), jax.jit(run, compiler_options=pdx.compiler_options())
    calls = {
        "pdx.simulate": lambda: run(model, u0, v0).block_until_ready(),
        "jax.jit(run)": lambda: user_jit(model, u0, v0).block_until_ready(),
        "jax.jit(run, compiler_options)": lambda: user_wide(model, u0, v0).block_until_ready(),
    }
    same = bool(np.array_equal(np.asarray(run(model, u0, v0)), np.asarray(user_jit(model, u0, v0))))
    best = interleaved(calls, seconds=seconds, min_rounds=5)
    plain = best["pdx.simulate"]["wall_s"]
    return {
        "n": n,
        "m": m,
        "steps": steps,
        "dtype": np.dtype(dtype).name,
        "bitwise_equal": same,
        "times": best,
        "ratio_to_plain": {k: v["wall_s"] / plain for k, v in best.items()},
    }


def main(argv=None) -> dict:
    parser = harness_parser(__doc__, "jit_styles.json", quick="a 32^2 grid, 5 steps, 0.2 s of turns")
    parser.add_argument("--grids", type=int, nargs="*", default=[256, 512])
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args(argv)
    if args.quick:
        args.grids, args.steps = [32], 5
    seconds = 0.2 if args.quick else 4.0
    with harness.precision(True):  # the float64 rows are float64; float32 arrays stay float32
        rows = [run_styles(n, 3, args.steps, d, seconds) for n in args.grids for d in (np.float32, np.float64)]
    print(
        markdown_table(
            [
                "n",
                "dtype",
                "pdx.simulate ms",
                "jax.jit(run) / plain",
                "jax.jit(run, compiler_options) / plain",
                "jax.jit(run) bitwise equal",
            ],
            [
                [
                    r["n"],
                    r["dtype"],
                    f"{1e3 * r['times']['pdx.simulate']['wall_s']:.1f}",
                    f"{r['ratio_to_plain']['jax.jit(run)']:.3f}",
                    f"{r['ratio_to_plain']['jax.jit(run, compiler_options)']:.3f}",
                    r["bitwise_equal"],
                ]
                for r in rows
            ],
        )
    )
    return write_json(args.out, {"compiler_options": pdx.compiler_options(), "rows": rows})


if __name__ == "__main__":
    main()
