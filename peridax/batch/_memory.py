"""Predicted device memory of a batched run, and the refusal of a batch that would not fit (:mod:`peridax.model._memory`'s style)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..integrate import FIELDS_PER_SAVE, Save, check_save
from ..model import Model, available_memory, check_memory, group_size, size_text


class MemoryEstimate(NamedTuple):
    """Bytes per device of a batched run: ``state + temporaries + saves = total``."""

    state: int  # the initial data u0, v0 (and an irreversible run's bond history) of every member
    temporaries: int  # the working set of the members computed at once and the saves they stack before writing them out
    saves: int  # what observe keeps, for every save of every member (and the final history)
    total: int


# Per member, in fields of N values: the working set of one velocity-Verlet step as XLA's CPU buffer
# assignment sizes it (the force is fused: no field per bond offset), one more in a vmapped chunk,
# and the copies of the bond history an irreversible run keeps.
WORKING_FIELDS, PADDED_FIELDS, HISTORY_COPIES = 6, 2, 3
SCALARS = 1024  # bytes per member: the model's areas and the run's scalars (a few hundred bytes, measured at 16^2)
TEMPORARY_SCALARS = 4096  # bytes per member computed at once: the loop's scalars and tuples (2.1 to 3.4 KiB measured)


def sweep_memory(
    model: Model,
    batch: int = 1,
    *,
    steps: int,
    save_every: int = 1,
    save: Save = "u",
    dtype: Any = None,
    chunk: int | None = None,
    irreversible: bool = False,
) -> MemoryEstimate:
    """Predicted device memory (bytes) of ``batch`` runs of ``model`` (a single or a stacked model).

    Per member, with ``N = nx ny`` nodes, ``P = (nx + 2 pad)(ny + 2 pad)`` padded nodes, ``K``
    stencil offsets, ``b`` bytes per value, ``H = K N b`` for an irreversible run (its bond history,
    else 0), ``s = size(observe(u, v))`` and ``n = steps / save_every``:

    - state ``2 N b + H + 1 KiB`` (``u0, v0``, the history, the model's areas and scalars), for every member;
    - saves ``(n + 1) s + H`` (the kept saves, the final history), for every member;
    - temporaries, for each of the ``c = chunk`` members computed at once (default: all):
      ``(6 N + 2 P) b + 4 KiB`` (:func:`member_working_set`), ``+ N b`` in a ``vmap``-ped chunk
      (``c > 1``), ``+ K N b`` for a stencil of at most 16 offsets when the whole batch is one
      ``vmap``; ``+ n s`` (the saves the loop stacks before they are written out) and ``+ 3 H``;
      plus ``3 H`` once when the members are looped (``c < batch``).

    ``chunk=1`` loops the members without a ``vmap`` (no copy of their inputs). The coefficients
    follow ``compiled.memory_analysis()`` (arguments + outputs + temporaries - aliases) of the
    compiled sweep on the CPU, which lay between 1.0x and 1.32x of it over 16² to 32², 1 to 8
    members, chunks of 1, 2 and the whole batch, every save kind and irreversible runs, except
    one ``vmap`` of a stencil of at most 16 offsets on 16² (1.8x: XLA keeps the per-offset fields at
    32² and not there). ``tests/test_limit.py`` checks 1.0x to 1.5x on two grids, two batch sizes,
    chunked and not, and an irreversible run; ``benchmarks/sweep.py`` tabulates it. It may overestimate, never much
    underestimate: it is the threshold a sweep is refused at. Left out: a body force's field.
    """
    dtype = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
    b, (nx, ny) = dtype.itemsize, model.grid.shape
    n, k = nx * ny, len(model.offsets)
    save = check_save(save)
    field = jax.ShapeDtypeStruct((nx, ny), dtype)
    history = k * n * b if irreversible else 0
    state = 2 * n * b + history + SCALARS
    stacked = steps // save_every * _save_bytes(save, field)
    live = batch if chunk is None else min(chunk, batch)
    one_vmap = live == batch > 1
    working = member_working_set(model, dtype, per_offset=one_vmap) + (live > 1) * n * b + TEMPORARY_SCALARS
    temporaries = live * (working + stacked + HISTORY_COPIES * history) + (live < batch) * HISTORY_COPIES * history
    parts = (batch * state, temporaries, batch * (stacked + _save_bytes(save, field) + history))
    return MemoryEstimate(parts[0], parts[1], parts[2], sum(parts))


def member_working_set(model: Model, dtype: Any = None, *, per_offset: bool = True) -> int:
    """Bytes one member's time step touches: ``(6 N + 2 P) b``, ``((K + 6) N + 2 P) b`` for a stencil of one group.

    The per-member temporaries of :func:`sweep_memory`. The bond sum loops over groups of at most
    16 offsets in float64, 32 in float32 (``peridax.model.group_size``); with one group, in one ``vmap`` of the whole batch, XLA may drop
    the loop and keep one field per offset (``per_offset=False``: leave those out).
    """
    dtype = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
    b, (nx, ny), p = dtype.itemsize, model.grid.shape, model.pad
    k = len(model.offsets)
    fields = k if per_offset and k <= group_size(dtype) else 0
    return ((WORKING_FIELDS + fields) * nx * ny + PADDED_FIELDS * (nx + 2 * p) * (ny + 2 * p)) * b


CACHE = Path("/sys/devices/system/cpu/cpu0/cache")
DEFAULT_CACHE = 2**20  # bytes, when the host does not say


def cache_bytes(level: int = 2) -> int:
    """Size (bytes) of one core's cache of ``level`` (Linux sysfs), or 1 MiB when it cannot be read."""
    for index in sorted(CACHE.glob("index*")):
        try:
            if int((index / "level").read_text()) == level and (index / "type").read_text().strip() != "Instruction":
                size = (index / "size").read_text().strip()
                return int(size[:-1]) * {"K": 2**10, "M": 2**20}[size[-1]] if size[-1] in "KM" else int(size)
        except (OSError, ValueError):
            break
    return DEFAULT_CACHE


# Fewest members a CPU chunk vmaps: chunks of 2 and 4 ran at 0.62x to 1.53x the speed of single runs,
# depending on the grid and the hour (slowest at 64²); chunks of 8 whose field fits L2 ran 1.07x to
# 1.42x faster in the quieter scan, 0.93x to 1.49x in the noisier one
# (benchmarks/results/sweep_chunks.json, sweep_chunks_loaded.json; docs/limit.md, "Chunks").
MIN_VMAP = 8


def auto_chunk(model: Model, per_device: int, dtype: Any, platform: str) -> int:
    """Members per ``vmap``-ped chunk when ``sweep(chunk=None)``: on a CPU, a wide chunk whose field fits one core's L2.

    On a CPU, the largest divisor ``c`` of ``per_device`` (so that ``lax.map`` compiles one body, no
    remainder) with ``c >= MIN_VMAP`` and ``c N b <= L2`` (one field of the chunk, ``N`` nodes of ``b``
    bytes, in one core's L2 cache); ``1`` when there is none: the members are looped, each running
    the program of a single run. On an accelerator the whole batch, which a wide ``vmap`` fills.
    """
    if platform != "cpu":
        return per_device
    field = model.grid.shape[0] * model.grid.shape[1] * jnp.dtype(dtype).itemsize
    widest = min(per_device, cache_bytes(2) // field)
    return max((c for c in range(MIN_VMAP, widest + 1) if per_device % c == 0), default=1)


def xla_bytes(compiled) -> int:
    """Bytes XLA allocates for a compiled program: arguments + outputs + temporaries - aliases (``memory_analysis()``)."""
    m = compiled.memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes)


def _save_bytes(save: Save, field: jax.ShapeDtypeStruct) -> int:
    """Bytes one save of ``save`` keeps for one member (fields, energies, the norm or the callable's pytree)."""
    scalar = field.dtype.itemsize
    if callable(save):
        return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(jax.eval_shape(save, field, field)))
    fields = FIELDS_PER_SAVE[save] * field.size * scalar
    energies = 6 * scalar if save in ("state", "energies") else 0
    return scalar * (1 if save == "norm" else 0) + fields + energies


def check_sweep_memory(
    model: Model,
    batch: int = 1,
    *,
    steps: int,
    save_every: int = 1,
    save: Save = "u",
    dtype: Any = None,
    chunk: int | None = None,
    irreversible: bool = False,
    memory: int | None = None,
    device: Any = None,
) -> MemoryEstimate:
    """Refuse ``batch`` runs per device whose :func:`sweep_memory` exceeds ``memory`` (bytes); return the estimate.

    ``memory``: the sweep's ``memory_limit`` (default: what ``device``, else the default device, has available).
    """
    need = sweep_memory(
        model, batch, steps=steps, save_every=save_every, save=save, dtype=dtype, chunk=chunk, irreversible=irreversible
    )
    given = memory is not None
    memory = available_memory(device or jax.local_devices()[0]) if not given else memory
    parts = ", ".join(f"{k} {size_text(getattr(need, k))}" for k in ("state", "temporaries", "saves"))
    check_memory(
        need.total,
        memory,
        what="the sweep",
        detail=f" per device ({batch} runs: {parts})",
        where="memory_limit =" if given else "what the device has available,",
        remedy="use fewer runs, more devices, save='norm' or a larger save_every",
    )
    return need
