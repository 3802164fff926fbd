"""How peridax compiles its entry points: ``eqx.filter_jit``, with 512-bit CPU vectors at top level.

On CPUs, XLA's LLVM backend prefers 256-bit vectors even where the hardware has 512-bit
ones. The stencil sums are bound by the arithmetic of one exponential per bond, so wider
vectors pay (1.2x for the force at 512², ``benchmarks/throughput.py`` times both widths),
with the same result to round-off. peridax asks for them per compilation, for its own
entry points only (``simulate``, the sweeps, the fits, scenes, plots), and not for the
rest of the process: XLA's CPU ``atan``/``atan2`` compiled for 512-bit vectors return
wrong values (zeros: ``jax.jit(jnp.arctan, compiler_options=...)`` on jax 0.10), so a process-wide setting would
change the results of a user's unrelated code. peridax's kernels use no ``atan``
(:class:`peridax.Arctan` evaluates it through ``asin``, which is right at both widths;
``tests/test_potentials.py::test_arctan_potential_is_right_at_both_cpu_vector_widths``).

Called at top level (no transformation is tracing: JAX's trace state is the one at import, which
``jax.extend.core.get_opaque_trace_state()`` compares; peridax is imported outside any trace),
an entry point compiles with :func:`compiler_options`. Called inside a caller's ``jit``,
``grad``, ``vmap`` or ``scan``, it is the plain ``eqx.filter_jit`` and the caller's options
apply (JAX refuses compile options on a nested ``jit``); on CPU peridax then warns (once per call site) that
``compiler_options=peridax.compiler_options()`` on the caller's ``jax.jit`` gives its kernels
the wide vectors back. An ``XLA_FLAGS`` that sets ``--xla_cpu_prefer_vector_width`` wins.
"""

from __future__ import annotations

import functools
import os
import warnings

import equinox as eqx
import jax
import jax.extend.core

_TOP_LEVEL = jax.extend.core.get_opaque_trace_state()  # the evaluation trace: nothing is tracing at import

FLAG = "xla_cpu_prefer_vector_width"


def compiler_options(backend: str | None = None) -> dict:
    """XLA compile options for peridax's kernels on ``backend`` (default: JAX's default backend).

    ``{"xla_cpu_prefer_vector_width": 512}`` on CPU, unless ``XLA_FLAGS`` already sets the
    vector width; ``{}`` on other backends.
    """
    backend = jax.default_backend() if backend is None else backend
    if backend != "cpu" or FLAG in os.environ.get("XLA_FLAGS", ""):
        return {}
    return {FLAG: 512}


def _warn_nested() -> None:
    """Say once per call site (Python's default warning filter) that a nested entry point loses the wide vectors."""
    if not compiler_options():
        return
    warnings.warn(
        "peridax: a peridax entry point (simulate, a sweep, a fit) is traced inside a transformation, so it compiles "
        "with the caller's XLA options "
        "(256-bit CPU vectors, about 1.2x slower than a top-level call); pass "
        "compiler_options=peridax.compiler_options() to your jax.jit to give its kernels 512-bit vectors",
        RuntimeWarning,
        stacklevel=3,
    )


def jit(fun):
    """``eqx.filter_jit(fun)``, compiled with :func:`compiler_options` when nothing is tracing (see the module doc)."""
    plain, wide = eqx.filter_jit(fun), {}

    def for_backend(backend: str):
        """The jitted function for ``backend`` (one ``eqx.filter_jit``, and its cache, per backend)."""
        if backend not in wide:
            options = compiler_options(backend)
            wide[backend] = eqx.filter_jit(fun, compiler_options=options) if options else plain  # type: ignore[call-overload]  # filter_jit's stubs omit the **jitkwargs it passes to jax.jit
        return wide[backend]

    @functools.wraps(fun)
    def call(*args, **kwargs):
        if jax.extend.core.get_opaque_trace_state() != _TOP_LEVEL:
            _warn_nested()
            return plain(*args, **kwargs)
        return for_backend(jax.default_backend())(*args, **kwargs)

    call.for_backend = for_backend
    return call
