"""The memory of one run: the estimate against XLA's buffers, and runs that would not fit refused up front."""

import jax
import jax.numpy as jnp
import pytest

import peridax as pdx
from peridax.integrate import _simulate as simulate_module
from peridax.model import _memory
from peridax.model._memory import host_memory


def _model(n: int, m: float = 3) -> pdx.Model:
    material = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Constant(), horizon=m / n)
    return pdx.Model(material, pdx.Grid((n, n), 1 / n, "periodic"))


# m = 2 in float32 (20 offsets) and m = 1.5 in float64 (8) fit one group of the stencil sums: XLA removed
# a loop of one trip and held 2K per-bond fields (3.3x and 2x the estimate) until the sums kept two groups
@pytest.mark.parametrize(
    "m, saves, dtype",
    [(3, 1, jnp.float32), (3, 20, jnp.float32), (3, 5, jnp.float64), (2, 1, jnp.float32), (1.5, 1, jnp.float64)],
)
def test_run_estimate_bounds_xla_buffers_within_15_percent(m, saves, dtype):
    model, n = _model(256, m), 256
    u = jnp.zeros((n, n), dtype)
    dt = 0.5 * float(model.stable_time_step())

    def run(mo, a, b):
        return pdx.simulate(mo, a, b, dt=dt, steps=20, save_every=20 // saves, throw=False)

    with pytest.warns(RuntimeWarning, match="traced inside a transformation"):
        mem = jax.jit(run).lower(model, u, u).compile().memory_analysis()
    measured = mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes
    estimate = _memory.run_memory(model.grid, u.dtype.itemsize, saves, fields_per_save=2)
    # an upper bound (the refusal must not pass a run that will not fit), not loose by more than 15%
    assert 0.85 * estimate <= measured <= estimate


@pytest.fixture
def never_compiled(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("the run was compiled before its memory was checked")

    monkeypatch.setattr(simulate_module, "_solve_jit", fail)


def _refusal(n_saves: int, fields: int, n: int = 2048, itemsize: int = 4) -> str:
    need = _memory.run_memory(pdx.Grid((n, n), 1 / n, "periodic"), itemsize, n_saves, fields)
    return f"needs about {need / 2**30:.4g} GiB (the state u, v is {_memory.size_text(2 * n * n * itemsize)})"


def test_simulate_that_would_not_fit_is_refused_before_compiling(never_compiled):
    model, memory = _model(2048), host_memory("MemTotal")
    assert memory is not None and _memory.device_memory()[0] == memory  # a CPU device reports no limit
    u = jnp.zeros((2048, 2048), jnp.float32)
    with pytest.raises(ValueError) as info:  # 20001 saves of u, v at 2048^2: about 940 GiB
        pdx.simulate(model, u, u, dt=1e-6, steps=20000, save_every=1, allow_unstable=True)
    message = str(info.value)
    assert _refusal(20000, 2) in message
    assert f"more than this machine's memory {memory / 2**30:.4g} GiB" in message
    assert "save_every" in message


def test_decomposed_run_that_would_not_fit_is_refused():
    model = _model(2048)
    u = jnp.zeros((2048, 2048), jnp.float32)
    with pytest.raises(ValueError) as info:
        pdx.batch.simulate_decomposed(model, u, u, dt=1e-6, steps=20000, save="u", allow_unstable=True, devices=1)
    assert _refusal(20000, 1) in str(info.value)


def test_a_run_that_fits_is_not_refused():
    _memory.check_run_memory(pdx.Grid((4096, 4096), 1 / 4096, "periodic"), 4, 1, 2, memory=2 * 2**30)
    with pytest.raises(ValueError, match=r"needs about 960 MiB .* more than the memory given 512 MiB; use a larger save_every"):
        _memory.check_run_memory(pdx.Grid((4096, 4096), 1 / 4096, "periodic"), 4, 1, 2, memory=2**29)
