"""The sweep's default batching: members per vmapped chunk from one core's L1 data cache and the member's working set."""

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


@pytest.mark.parametrize("n", [16, 64, 256])
def test_chunk_fits_the_cache_and_divides_the_batch(n, monkeypatch):
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=1: 2 * 2**20)
    model = _model(n)
    per_member = _memory.member_working_set(model, jnp.float64)
    nx, p = n, model.pad  # (6 N + 2 P) b, the per-member temporaries of sweep_memory (K = 44 > 16: no per-offset fields)
    assert per_member == (6 * nx * nx + 2 * (nx + 2 * p) ** 2) * 8
    for batch in (1, 2, 8, 12, 32):
        chunk = _memory.auto_chunk(model, batch, jnp.float64, "cpu")
        assert batch % chunk == 0 and 1 <= chunk <= batch
        assert chunk == 1 or chunk * per_member <= 2 * 2**20
        # the largest such divisor: the next divisor up would not fit
        bigger = [c for c in range(chunk + 1, batch + 1) if batch % c == 0]
        assert not bigger or bigger[0] * per_member > 2 * 2**20
        assert _memory.auto_chunk(model, batch, jnp.float64, "gpu") == batch  # an accelerator takes the whole batch
    if n == 256:  # 3.8 MB per member: past a 2 MiB cache, one member at a time
        assert _memory.auto_chunk(model, 32, jnp.float64, "cpu") == 1


def test_the_default_reads_the_l1_data_cache(monkeypatch):
    levels = []
    monkeypatch.setattr(_memory, "cache_bytes", lambda level=2: levels.append(level) or 2**30)
    assert _memory.auto_chunk(_model(16), 6, jnp.float64, "cpu") == 6 and levels == [1]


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
