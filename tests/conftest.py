"""Tests run in float64 (x64 enabled) unless a test asks for float32 explicitly.

The session's processes share their compiled programs: the first ``pytest_configure`` (the only
process without xdist, xdist's controller with it) makes a fresh directory for JAX's persistent
compilation cache and exports it in the environment, which xdist's workers, the command-line
children, the notebook kernels and the documentation's child runs inherit. A program one process
has compiled (the same HLO and compile options) is read back by the others instead of compiled
again. The directory is removed at the end of the session; nothing outlives it.

The tests' programs compile with LLVM's cheapest pipeline (``TEST_XLA_FLAGS``, exported the same
way): what they assert (identities to round-off, orders, bitwise equality of two paths compiled
alike) holds at any optimization level, and small grids spend most of their time compiling. The
documentation pages and notebooks run with XLA's defaults, as a user runs them
(:func:`user_environ`); the benchmarks and the command line outside the tests are untouched.
"""

import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)

CACHE_DIR = "JAX_COMPILATION_CACHE_DIR"
MIN_COMPILE_S = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"
TEST_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
_OWNED = pytest.StashKey[str]()


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the first process: xdist's workers and every child inherit its environment
        if CACHE_DIR not in os.environ:
            config.stash[_OWNED] = os.environ[CACHE_DIR] = tempfile.mkdtemp(prefix="peridax-tests-xla-cache-")
            os.environ[MIN_COMPILE_S] = "0.2"  # cheaper programs compile faster than they are written and read
        if TEST_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):
            os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()
    if CACHE_DIR in os.environ:
        jax.config.update("jax_compilation_cache_dir", os.environ[CACHE_DIR])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ.get(MIN_COMPILE_S, 1.0)))


def pytest_unconfigure(config):
    owned = config.stash.get(_OWNED, None)
    if owned is not None:
        shutil.rmtree(owned, ignore_errors=True)
        del os.environ[CACHE_DIR], os.environ[MIN_COMPILE_S]
    if not hasattr(config, "workerinput"):
        os.environ["XLA_FLAGS"] = _without_test_flags(os.environ.get("XLA_FLAGS", ""))


def _without_test_flags(flags: str) -> str:
    return flags.replace(TEST_XLA_FLAGS, "").strip()


@pytest.fixture
def user_environ():
    """``os.environ`` as a user's process has it, with ``extra`` set: XLA's default optimization (no ``TEST_XLA_FLAGS``)."""

    def environ(**extra):
        env = dict(os.environ, **extra)
        flags = _without_test_flags(env.get("XLA_FLAGS", ""))
        if flags:
            env["XLA_FLAGS"] = flags
        else:
            env.pop("XLA_FLAGS", None)
        return env

    return environ
