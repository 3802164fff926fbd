"""Compiled size of a notched, irreversible ``simulate`` run (lowering only; no step is run).

Scene: a dirichlet ``n^2`` grid (default 2048^2), m = 3, exponential potential, linear J, float32,
an edge notch across a third of the body, ``irreversible=True``, 10 steps saved every 5.
The run is ``jax.jit`` of a function of ``(model, u0)`` calling ``pdx.simulate`` (the model and
the initial field passed as arguments, as ``simulate`` passes them to its own compiled loop); it
is lowered and we record the StableHLO text length, the bytes of the constants folded into it,
and (with ``--compile``) XLA's ``memory_analysis()`` of the compiled program. Per-bond fields
baked in as constants show up in both; fields passed at run time show up as argument bytes.

    python -m benchmarks compiled_size --label after                  # this checkout
    PYTHONPATH=/path/to/old/checkout python -m benchmarks compiled_size --label before
    python -m benchmarks compiled_size --label after --n 512 --compile

Each call merges its entry into ``results/compiled_size.json`` (``--out``) under ``label`` and ``n``.
"""

from __future__ import annotations

import json
import pathlib
import platform
import re
import time
import warnings

from benchmarks import harness


def lowered_run(n: int):
    """``jax.jit`` of the notched irreversible run, lowered for its model and initial field (JAX's ``Lowered``)."""
    import jax
    import jax.numpy as jnp

    import peridax as pdx

    h = 1.0 / n
    material = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * h)
    model = pdx.Model(material, pdx.Grid((n, n), h, "dirichlet"), notch=[(-0.1, 0.5), (0.33, 0.5)])
    u0 = jnp.zeros((n, n), jnp.float32)
    dt = 0.5 * float(model.stable_time_step())

    def run(model, u0):
        return pdx.simulate(model, u0, u0, dt=dt, steps=10, save_every=5, irreversible=True)

    with (
        warnings.catch_warnings()
    ):  # the options are XLA's defaults here: peridax's advice for nested entry points does not apply
        warnings.filterwarnings("ignore", message="peridax: a peridax entry point", category=RuntimeWarning)
        return jax.jit(run).lower(model, u0)


def constant_bytes(text: str) -> int:
    """Bytes of the dense hex constants in StableHLO text (``dense<"0x...">``: two hex digits a byte)."""
    return sum(len(m) // 2 for m in re.findall(r'dense<"0x([0-9A-Fa-f]+)">', text))


def measure(n: int, compile_too: bool) -> dict:
    start = time.perf_counter()
    lowered = lowered_run(n)
    text = lowered.as_text()
    entry = {
        "n": n,
        "lower_s": round(time.perf_counter() - start, 2),
        "stablehlo_chars": len(text),
        "constant_bytes": constant_bytes(text),
    }
    if compile_too:
        start = time.perf_counter()
        memory = lowered.compile().memory_analysis()
        entry["compile_s"] = round(time.perf_counter() - start, 2)
        for field in ("argument_size_in_bytes", "output_size_in_bytes", "temp_size_in_bytes", "generated_code_size_in_bytes"):
            entry[field] = int(getattr(memory, field))
    return entry


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "compiled_size.json", quick="n = 64, label quick")
    parser.add_argument("--label", help="key of this entry, e.g. before / after (required unless --quick)")
    parser.add_argument("--n", type=int, default=2048)
    parser.add_argument("--compile", action="store_true", help="also compile and record XLA's memory analysis")
    opts = parser.parse_args(argv)
    if opts.quick:
        opts.n, opts.label = 64, opts.label or "quick"
    if opts.label is None:
        parser.error("compiled_size needs --label (the key of this entry, e.g. before / after)")
    import jax

    entry = measure(opts.n, opts.compile)
    entry.update(
        jax=jax.__version__,
        backend=jax.default_backend(),
        machine=platform.machine(),
        note="shared machine (2 cores, ~8 users): lower_s/compile_s are indicative only",
    )
    path = pathlib.Path(opts.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    results.setdefault(opts.label, {})[str(opts.n)] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps({opts.label: entry}, indent=2))
    return results


if __name__ == "__main__":
    main()
