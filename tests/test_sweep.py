"""The sweep's default batching: members per vmapped chunk, at least MIN_VMAP wide, one chunk's field in one core's L2 cache."""

import jax.numpy as jnp
import pytest

import peridax as pdx
from peridax.batch import _memory


def _model(n: int, m: float = 3.0):
    grid = pdx.Grid((n, n), 1 / n, "periodic")
    return pdx.Model(pdx.Material(pdx.Exponential(1.0, 1.0), pdx.Linear(), horizon=m / n), grid)


def _fake_cache(root, sizes):
    for i, (level, kind, size) in enumerate(sizes):
        d = root / f"index{i}"
        d.mkdir()
        (d / "level").write_text(f"{level}\n")
        (d / "type").write_text(f"{kind}\n")
        (d / "size").write_text(f"{size}\n")


def test_cache_size_is_read_from_sysfs(tmp_path, monkeypatch):
    _fake_cache(tmp_path, [(1, "Data", "48K"), (1, "Instruction", "64K"), (2, "Unified", "2048K"), (3, "Unified", "32M")])
    monkeypatch.setattr(_memory, "CACHE", tmp_path)
    assert _memory.cache_bytes(1) == 48 * 2**10
    assert _memory.cache_bytes(2) == 2 * 2**20 and _memory.cache_bytes(3) == 32 * 2**20
    monkeypatch.setattr(_memory, "CACHE", tmp_path / "absent")
    assert _memory.cache_bytes(2) == _memory.DEFAULT_CACHE


@pytest.mark.parametrize("n, dtype", [(16, jnp.float64), (64, jnp.float64), (256, jnp.float64), (256, jnp.float32)])
def test_chunk_is_wide_fits_the_l2_cache_and_divides_the_batch(n, dtype, monkeypatch):
    l2 = 2 * 2**20
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=2: l2)
    model = _model(n)
    field = n * n * jnp.dtype(dtype).itemsize

    def allowed(c, batch):  # a chunk the rule may pick: divides the batch, at least MIN_VMAP wide, one field in L2
        return batch % c == 0 and c >= _memory.MIN_VMAP and c * field <= l2

    for batch in (1, 2, 4, 7, 8, 12, 16, 32, 64):
        chunk = _memory.auto_chunk(model, batch, dtype, "cpu")
        assert chunk == max([c for c in range(1, batch + 1) if allowed(c, batch)], default=1)
        assert batch % chunk == 0 and (chunk == 1 or allowed(chunk, batch))
        assert _memory.auto_chunk(model, batch, dtype, "gpu") == batch  # an accelerator takes the whole batch
    expected = {(16, "float64"): 64, (64, "float64"): 32, (256, "float64"): 1, (256, "float32"): 8}
    assert _memory.auto_chunk(model, 32 if n > 16 else 64, dtype, "cpu") == expected[n, jnp.dtype(dtype).name]
    assert _memory.auto_chunk(model, 4, dtype, "cpu") == 1  # narrower than MIN_VMAP: a loop of single runs


def test_the_default_reads_the_l2_cache(monkeypatch):
    levels = []
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=1: levels.append(level) or 2**30)
    assert _memory.auto_chunk(_model(16), 16, jnp.float64, "cpu") == 16 and levels == [2]


def test_float32_members_are_half_the_working_set():
    model = _model(64)
    assert 2 * _memory.member_working_set(model, jnp.float32) == _memory.member_working_set(model, jnp.float64)


def test_the_default_chunk_runs_what_chunk_one_runs(monkeypatch):
    """chunk=None on a small cache (one member per chunk) is the chunk=1 program: equal results, bitwise."""
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=1: 1)
    model = _model(16, 1.5)
    models = [model, pdx.Model(pdx.Material(pdx.Exponential(2.0, 1.0), pdx.Linear(), horizon=1.5 / 16), model.grid)]
    u0 = pdx.limit.standing_wave(model.grid, (1, 1), 1e-3)
    kwargs = dict(dt=1e-3, steps=4, save_every=2, devices=1)
    auto = pdx.batch.sweep(models, u0, 0 * u0, **kwargs)
    one = pdx.batch.sweep(models, u0, 0 * u0, chunk=1, **kwargs)
    assert jnp.array_equal(auto.saved, one.saved)


def test_a_wide_default_chunk_computes_the_loop_of_single_runs(monkeypatch):
    """8 members on 16² (2 KiB fields): the default vmaps all 8; equal to chunk=1's runs to float64 round-off."""
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=2: 2 * 2**20)
    grid = _model(16).grid
    models = [
        pdx.Model(pdx.Material(pdx.Exponential(1.0 + 0.1 * i, 1.0), pdx.Linear(), horizon=1.5 / 16), grid) for i in range(8)
    ]
    assert _memory.auto_chunk(models[0], 8, jnp.float64, "cpu") == 8
    u0 = pdx.limit.standing_wave(grid, (1, 1), 1e-3)
    kwargs = dict(dt=1e-3, steps=20, save_every=10, devices=1)
    wide = pdx.batch.sweep(models, u0, 0 * u0, **kwargs).saved
    one = pdx.batch.sweep(models, u0, 0 * u0, chunk=1, **kwargs).saved
    scale = float(jnp.max(jnp.abs(one)))
    assert scale > 0 and float(jnp.max(jnp.abs(wide - one))) <= 1e-13 * scale
