r"""Runs across devices: a sweep's batch axis on a ``Mesh``, and one run split into slabs with halo exchange.

**Batch sharding.** A stacked model and its initial data are placed with a
``NamedSharding(Mesh(devices, ("batch",)), PartitionSpec("batch"))``; the loop
runs under ``shard_map`` over that mesh, each device on its own members, no communication.

**Domain decomposition.** One run on ``P`` devices: the grid is cut along x
into ``P`` slabs of ``nx / P`` rows. Each step, every slab receives the
``pad`` (stencil width) rows on either side from its neighbours
(``lax.ppermute``, a ring for periodic grids, zeros at the ends for a
zero Dirichlet collar) and evaluates the model's own force kernel on the
extended slab; rows whose stencil reaches past the extension are discarded.
The arithmetic of every kept node is that of the single-device run.

**Several hosts.** JAX's own ``jax.distributed.initialize(coordinator_address,
num_processes, process_id)`` on every host, before any other JAX call, makes
``jax.devices()`` list the devices of all hosts; the functions here then use
them like local ones.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import _checks, _compile
from ._grid import Grid
from ._model import Model
from ._verlet import SAVES, SweepResult, observer, report, verlet


def resolve_devices(devices: int | Sequence[Any] | None) -> list:
    """The devices to use: ``None`` (all visible), a count (the first ones) or an explicit list."""
    visible = jax.devices()
    if devices is None:
        return list(visible)
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        if not 1 <= devices <= len(visible):
            raise ValueError(f"devices must be between 1 and the {len(visible)} visible devices, got {devices}")
        return list(visible[:devices])
    devices = list(devices)
    if not devices:
        raise ValueError("devices must name at least one device")
    return devices


def batch_mesh(devices: list) -> Mesh | None:
    """The one-axis ``("batch",)`` mesh over ``devices`` (``None`` for a single device)."""
    return None if len(devices) == 1 else Mesh(np.asarray(devices), ("batch",))


def shard_batch(tree, devices: list):
    """Place every array leaf of ``tree`` with its leading (batch) axis split over ``devices``."""
    if len(devices) == 1:
        return tree
    sharding = NamedSharding(batch_mesh(devices), PartitionSpec("batch"))
    return jax.tree.map(lambda x: jax.device_put(x, sharding) if eqx.is_array(x) else x, tree)


def available_memory(device) -> int | None:
    """Bytes a run may use on ``device``: its reported limit, else the host's available memory."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES") if hasattr(os, "sysconf") else None


def simulate_decomposed(model: Model, u0, v0, *, dt, steps: int, save_every: int = 1, save: str = "u",
                        devices: int | Sequence[Any] | None = None, allow_unstable: bool = False, throw: bool = True):
    """One run of ``model`` split across ``devices`` by slabs along x with halo exchange (``shard_map``).

    Args:
        model: a periodic model, or a Dirichlet model without a mask (zero collar).
        u0, v0, dt, steps, save_every: as in :func:`peridax.simulate`.
        save: ``"u"``, ``"uv"`` or ``"norm"`` (callables cannot be split across devices).
        devices: ``None`` (all visible), a count, or a list; their number must divide ``nx``
            and leave at least ``model.pad`` rows per slab.
    Returns:
        A :class:`peridax.SweepResult` without a batch axis, equal to the single-device run to round-off.
    """
    grid, p = model.grid, model.pad
    if grid.boundary not in ("periodic", "dirichlet") or (grid.boundary == "dirichlet" and grid.is_masked):
        raise ValueError(f"simulate_decomposed supports periodic grids and unmasked dirichlet grids; got {grid.boundary!r}"
                         + (" with a mask" if grid.is_masked else ""))
    _checks.choice("save", save, SAVES)
    devices = resolve_devices(devices)
    n, nx = len(devices), grid.shape[0]
    if nx % n or nx // n < p:
        raise ValueError(f"grid.shape[0] = {nx} must split into {n} slabs of equal height >= the stencil width {p} "
                         f"(nx divisible by the device count); use {n} devices with nx a multiple of {n}, or fewer devices")
    steps = _checks.integer("steps", steps, minimum=1)
    save_every = _checks.integer("save_every", save_every, minimum=1)
    if steps % save_every:
        raise ValueError(f"save_every must divide steps; got steps={steps}, save_every={save_every}")
    dtype = jnp.result_type(u0, v0, float)
    _checks.field("u0", u0, grid.shape)
    _checks.field("v0", v0, grid.shape)
    _checks.positive("dt", dt)
    if not allow_unstable and _checks.is_concrete((model, dt)) and float(dt) > float(model.stable_time_step()) * (1 + 1e-9):
        raise ValueError(f"dt = {float(dt):.6g} s exceeds model.stable_time_step() = {float(model.stable_time_step()):.6g} s")
    slab = _slab_model(model, nx // n)
    mesh = Mesh(np.asarray(devices), ("x",))
    fields = NamedSharding(mesh, PartitionSpec("x", None))
    u0, v0 = (jax.device_put(jnp.asarray(a, dtype), fields) for a in (u0, v0))
    saved, bad = _decomposed(slab, u0, v0, jnp.asarray(dt, dtype), mesh, p, steps, save_every, save)
    t = jnp.asarray(dt, dtype) * (save_every * jnp.arange(steps // save_every + 1, dtype=dtype))
    bad = np.asarray(bad)
    result = SweepResult(t, saved, jnp.asarray(int(bad[bad >= 0].min()) if np.any(bad >= 0) else -1))
    if throw:
        report(jax.tree.map(lambda x: x[None], result))
    return result


def _slab_model(model: Model, rows: int) -> Model:
    """The model on one slab extended by ``pad`` rows each side, with the full model's offsets and areas."""
    g, p = model.grid, model.pad
    grid = Grid((rows + 2 * p, g.shape[1]), g.spacing, g.boundary)
    slab = Model(model.material, grid, model.quadrature)
    if not np.array_equal(slab.offsets, model.offsets):  # the model was built with a larger stencil_radius
        slab = Model(model.material, grid, model.quadrature, stencil_radius=p)
    return eqx.tree_at(lambda s: s.area, slab, model.area)


@_compile.jit
def _decomposed(slab, u0, v0, dt, mesh, p, steps, save_every, save):
    n = mesh.devices.size
    ring = slab.grid.boundary == "periodic"
    to_right = [(i, (i + 1) % n) for i in range(n) if ring or i + 1 < n]
    to_left = [(i, (i - 1) % n) for i in range(n) if ring or i > 0]
    h2 = slab.grid.cell_area
    local = observer("uv" if save == "uv" else "u", h2)

    def run(u, v):
        rows = u.shape[0]

        def force(u):
            below = jax.lax.ppermute(u[-p:], "x", to_right)  # my last rows are my right neighbour's left halo
            above = jax.lax.ppermute(u[:p], "x", to_left)
            return slab.force(jnp.concatenate([below, u, above]))[p : p + rows]

        def observe(u, v):
            if save == "norm":
                return jnp.sqrt(jax.lax.psum(h2 * jnp.sum(u * u), "x"))
            return local(u, v)

        saves, bad = verlet(force, slab.material.density.astype(u.dtype), u, v, dt, steps, save_every, observe)
        return saves, bad[None]

    spec = PartitionSpec(None, "x", None)
    out = (PartitionSpec() if save == "norm" else (spec, spec) if save == "uv" else spec, PartitionSpec("x"))
    fields = PartitionSpec("x", None)
    return jax.shard_map(run, mesh=mesh, in_specs=(fields, fields), out_specs=out, check_vma=False)(u0, v0)
