"""Compiled size of a notched, irreversible ``simulate`` run (lowering only; no step is run).

Scene: a dirichlet ``n^2`` grid (default 2048^2), m = 3, exponential potential, linear J, float32,
an edge notch across a third of the body, ``irreversible=True``, 10 steps saved every 5.
``simulate`` is stopped just before its compiled loop runs; that loop is lowered with the same
arguments and we record the StableHLO text length, the bytes of the constants folded into it,
and (with ``--compile``) XLA's ``memory_analysis()`` of the compiled program. Per-bond fields
baked in as constants show up in both; fields passed at run time show up as argument bytes.

    python benchmarks/compiled_size.py --label after                  # this checkout
    PYTHONPATH=/path/to/old/checkout python benchmarks/compiled_size.py --label before
    python benchmarks/compiled_size.py --label after --n 512 --compile

Each call merges its entry into ``benchmarks/results/compiled_size.json`` under ``label`` and ``n``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import re
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from peridax.integrate import _simulate as _integrate

RESULTS = pathlib.Path(__file__).parent / "results" / "compiled_size.json"


class _Captured(Exception):
    """Raised by the stand-in for ``_integrate._run`` to stop ``simulate`` with its arguments."""


def loop_arguments(n: int) -> tuple:
    """The arguments ``simulate`` passes to its compiled loop for the notched irreversible scene."""
    h = 1.0 / n
    material = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * h)
    model = pdx.Model(material, pdx.Grid((n, n), h, "dirichlet"), notch=[(-0.1, 0.5), (0.33, 0.5)])
    u0 = jnp.zeros((n, n), jnp.float32)
    dt = 0.5 * float(model.stable_time_step())

    def capture(*args):
        raise _Captured(args)

    run, _integrate._run = _integrate._run, capture
    try:
        pdx.simulate(model, u0, u0, dt=dt, steps=10, save_every=5, irreversible=True)
    except _Captured as captured:
        return captured.args[0]
    finally:
        _integrate._run = run
    raise RuntimeError("simulate returned without calling its compiled loop")


def constant_bytes(text: str) -> int:
    """Bytes of the dense hex constants in StableHLO text (``dense<"0x...">``: two hex digits a byte)."""
    return sum(len(m) // 2 for m in re.findall(r'dense<"0x([0-9A-Fa-f]+)">', text))


def measure(n: int, compile_too: bool) -> dict:
    args = loop_arguments(n)
    start = time.perf_counter()
    lowered = _integrate._run_jit.for_backend(jax.default_backend()).lower(*args).lowered  # JAX's Lowered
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


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--label", required=True, help="key of this entry, e.g. before / after")
    parser.add_argument("--n", type=int, default=2048)
    parser.add_argument("--compile", action="store_true", help="also compile and record XLA's memory analysis")
    opts = parser.parse_args()
    entry = measure(opts.n, opts.compile)
    entry.update(
        jax=jax.__version__,
        backend=jax.default_backend(),
        machine=platform.machine(),
        note="shared machine (2 cores, ~8 users): lower_s/compile_s are indicative only",
    )
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results.setdefault(opts.label, {})[str(opts.n)] = entry
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps({opts.label: entry}, indent=2))


if __name__ == "__main__":
    np.set_printoptions(threshold=10)
    main()
