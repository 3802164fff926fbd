"""How peridax compiles: plain ``eqx.filter_jit``, with 512-bit CPU vectors asked for once, per process.

On CPUs, XLA's LLVM backend prefers 256-bit vectors even where the hardware has 512-bit
ones. The stencil sums are bound by the arithmetic of one exponential per bond, so wider
vectors pay (about 1.2x for the force at 512², ``benchmarks/throughput.py`` times both
widths), with the same result to round-off. XLA reads that preference from ``XLA_FLAGS``
when its CPU client starts, so peridax adds ``--xla_cpu_prefer_vector_width=512`` to
``XLA_FLAGS`` when it is imported, unless

* ``XLA_FLAGS`` already sets the vector width (the user's choice wins),
* ``PERIDAX_CPU_VECTOR_WIDTH=default`` is set in the environment (opt out), or
* JAX's backends have already started (the flag can no longer take effect; peridax
  then warns once, and :func:`compiler_options` returns the per-compilation option
  for the user's own ``jax.jit``).

The preference holds for every CPU compilation of the process, so ``pdx.simulate(...)``
and ``jax.jit(pdx.simulate)(...)`` (or any ``jax.jit`` of the user's around peridax code)
compile to the same program. Other backends ignore the flag.
"""

from __future__ import annotations

import os
import warnings

import equinox as eqx
import jax

FLAG = "xla_cpu_prefer_vector_width"
OPT_OUT = "PERIDAX_CPU_VECTOR_WIDTH"

jit = eqx.filter_jit


def _backends_started() -> bool:
    from jax._src import xla_bridge  # no public query for "has a backend been created"

    return bool(xla_bridge.backends_are_initialized())


def request_wide_vectors() -> bool:
    """Add ``--xla_cpu_prefer_vector_width=512`` to ``XLA_FLAGS`` if it can still take effect; True if it did."""
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG in flags or os.environ.get(OPT_OUT, "").lower() == "default":
        return False
    if _backends_started():
        warnings.warn(
            "peridax was imported after JAX's backends started, so its CPU kernels compile with XLA's "
            f"default vector width (about 1.2x slower). Import peridax before running JAX code, set "
            f"XLA_FLAGS=--{FLAG}=512, or pass compiler_options=peridax.compiler_options() to jax.jit; "
            f"{OPT_OUT}=default silences this.",
            stacklevel=3,
        )
        return False
    os.environ["XLA_FLAGS"] = f"{flags} --{FLAG}=512".strip()
    return True


def compiler_options(backend: str | None = None) -> dict:
    """Per-compilation XLA options that give a ``jax.jit`` peridax's vector width on ``backend``.

    ``{}`` when the process-wide flag is in ``XLA_FLAGS`` (every compilation has it already), on
    other backends than CPU, and under the opt-out; else ``{"xla_cpu_prefer_vector_width": 512}``.
    """
    backend = jax.default_backend() if backend is None else backend
    if backend != "cpu" or FLAG in os.environ.get("XLA_FLAGS", "") or os.environ.get(OPT_OUT, "").lower() == "default":
        return {}
    return {FLAG: 512}


WIDE_VECTORS = request_wide_vectors()  # at import, before any array exists: see the module docstring
