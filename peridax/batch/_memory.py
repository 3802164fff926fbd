"""Predicted device memory of a batched run, and the refusal of a batch that would not fit."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .._model import Model
from ..integrate._stepper import Save, check_save
from . import _sharding


class MemoryEstimate(NamedTuple):
    """Bytes per device of a batched run: ``state + temporaries + saves = total``."""

    state: int  # the initial data u0, v0 of every member
    temporaries: int  # the loop's carry, the padded field and the per-bond terms of every member
    saves: int  # what observe keeps, for every save of every member
    total: int


def sweep_memory(
    model: Model,
    batch: int = 1,
    *,
    steps: int,
    save_every: int = 1,
    save: Save = "u",
    dtype: Any = None,
    chunk: int | None = None,
) -> MemoryEstimate:
    """Predicted device memory (bytes) of ``batch`` runs of ``model`` (a single or a stacked model).

    Per member, with ``N = nx ny`` nodes, ``P = (nx + 2 pad)(ny + 2 pad)`` padded nodes,
    ``K`` stencil offsets and ``b`` bytes per value: state ``2 N b`` (``u0, v0``);
    temporaries ``(K + 5) N b + 2 P b`` (the compiled force keeps one field per bond
    offset live, plus the carry ``u, v_{1/2}`` and the kept ``u, v`` and the padded field,
    as XLA's buffer assignment on the CPU shows, ``benchmarks/sweep.py``); saves
    ``(steps / save_every + 1) * size(observe(u, v))``. State and saves are held for every
    member, temporaries for the ``chunk`` members computed at once (default: all).
    """
    dtype = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
    b, (nx, ny), p = dtype.itemsize, model.grid.shape, model.pad
    n, k = nx * ny, len(model.offsets)
    field = jax.ShapeDtypeStruct((nx, ny), dtype)
    per_save = _save_bytes(check_save(save), field)
    state = 2 * n * b
    temporaries = ((k + 5) * n + 2 * (nx + 2 * p) * (ny + 2 * p)) * b
    saves = (steps // save_every + 1) * per_save
    live = batch if chunk is None else min(chunk, batch)
    parts = (batch * state, live * temporaries, batch * saves)
    return MemoryEstimate(parts[0], parts[1], parts[2], sum(parts))


def _save_bytes(save: Save, field: jax.ShapeDtypeStruct) -> int:
    """Bytes one save of ``save`` keeps for one member (fields, energies, the norm or the callable's pytree)."""
    scalar = field.dtype.itemsize
    if callable(save):
        return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(jax.eval_shape(save, field, field)))
    fields = {"state": 2, "uv": 2, "u": 1}.get(save, 0) * field.size * scalar
    energies = 6 * scalar if save in ("state", "energies") else 0
    return scalar * (1 if save == "norm" else 0) + fields + energies


def check_memory(need: MemoryEstimate, limit, device, per_device):
    limit = _sharding.available_memory(device) if limit is None else limit
    if limit is not None and need.total > limit:
        raise ValueError(
            f"the sweep needs about {need.total / 2**20:.1f} MiB per device ({per_device} runs: state "
            f"{need.state / 2**20:.1f}, temporaries {need.temporaries / 2**20:.1f}, saves {need.saves / 2**20:.1f} MiB), "
            f"more than the {limit / 2**20:.1f} MiB allowed; use fewer runs, more devices, save='norm' or a larger save_every"
        )
