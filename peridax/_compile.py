"""How peridax compiles its entry points: ``eqx.filter_jit`` with the XLA options of :func:`compiler_options`.

On CPUs, XLA's LLVM backend prefers 256-bit vectors even where the hardware has 512-bit ones.
The stencil sums are bound by the arithmetic of one exponential per bond, so wider vectors
pay: on the AVX-512 machine of docs/speed.md, 512-bit vectors make the force 1.17-1.81x
faster on grids of 512² and up (``benchmarks/throughput.py`` times both widths), with the
same result to round-off. The option is per compilation, so it applies to peridax's own
jitted functions (``simulate``, the sweeps, the fits) and not to the rest of the user's
process. Code the user jits around peridax compiles with the user's options; pass
``compiler_options=peridax.compiler_options()`` to ``jax.jit`` for the same speed. On
CPUs without 512-bit vectors the preference cannot be met and LLVM keeps the widest the
target has. An ``XLA_FLAGS`` that sets ``--xla_cpu_prefer_vector_width`` is left to win.
"""

from __future__ import annotations

import functools
import os

import equinox as eqx
import jax


def compiler_options(backend: str | None = None) -> dict:
    """XLA compile options for peridax's kernels on ``backend`` (default: JAX's default backend).

    ``{"xla_cpu_prefer_vector_width": 512}`` on CPU, unless ``XLA_FLAGS`` already sets the
    vector width; ``{}`` on other backends.
    """
    backend = jax.default_backend() if backend is None else backend
    if backend != "cpu" or "xla_cpu_prefer_vector_width" in os.environ.get("XLA_FLAGS", ""):
        return {}
    return {"xla_cpu_prefer_vector_width": 512}


def jit(fun):
    """``eqx.filter_jit(fun)``, compiled with :func:`compiler_options` when it is called at top level.

    Called with traced arguments (under the caller's ``jit``, ``grad``, ``vmap`` or ``scan``), or
    from inside the caller's ``jit`` through a closure, it is the plain ``eqx.filter_jit``: inside
    a ``jit`` the caller's options apply (JAX refuses compile options on a nested ``jit``).
    """
    plain, wide = eqx.filter_jit(fun), {}

    def for_backend(backend: str):
        """The jitted function for ``backend`` (one ``eqx.filter_jit``, and its cache, per backend)."""
        if backend not in wide:
            options = compiler_options(backend)
            wide[backend] = eqx.filter_jit(fun, compiler_options=options) if options else plain
        return wide[backend]

    @functools.wraps(fun)
    def call(*args, **kwargs):
        if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves((args, kwargs))):
            return plain(*args, **kwargs)
        try:
            return for_backend(jax.default_backend())(*args, **kwargs)
        except ValueError as error:  # staged by the caller through a closure, with no traced argument
            if "compiler_options" not in str(error):
                raise
            return plain(*args, **kwargs)

    call.for_backend = for_backend
    return call
