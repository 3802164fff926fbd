r"""Batched runs: one compiled velocity-Verlet loop, ``vmap``-ped over a stack of models (docs/physics.md §5).

A *stack* of models is one :class:`Model` pytree whose array leaves (areas,
horizon, density, ``fp0``, ``finf``, ``J`` coefficients) carry a leading batch
axis; its static configuration (grid, quadrature, stencil offsets) is shared.
Models of different horizons share offsets when they are built with one
``stencil_radius`` ``R``: every member then sums over the ``(2R + 1)^2 - 1``
offsets of the square of reach ``R``, with zero area past its own horizon.
That padding costs ``((2R + 1)^2 - 1) / K_i`` times the bond evaluations of
member ``i``'s own stencil of ``K_i`` offsets (80 / 44 = 1.82 for ``m = 3``
itself, more for the smaller horizons; ``benchmarks/sweep.py`` measures it).

On each device the members run in chunks of ``chunk`` ``vmap``-ped members,
the chunks looped by ``lax.map`` (by default, on a CPU, chunks of at least 8 members whose
field fits one core's L2 cache, else one member at a time; the whole batch on an accelerator);
with ``chunk=1`` the loop runs each member's own program, ``simulate``'s, with no ``vmap``; across
devices the batch axis is sharded (:mod:`peridax.batch._sharding`).

Saves are reduced to what the caller asks for: the fields ``"u"``, both fields
``"uv"``, only the norm ``"norm"`` (``||u||_L2 = (h^2 sum u^2)^(1/2)`` per save),
or any callable ``observe(u, v) -> pytree``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import _checks, _compile
from ..integrate import (
    AbstractAdjoint,
    AutodiffAdjoint,
    Limits,
    RunOptions,
    Save,
    Solution,
    check_save,
    prepare,
    report,
    solve_model,
)
from ..model import Model
from . import _sharding
from ._memory import auto_chunk, check_sweep_memory, xla_bytes


def stack_models(models: Sequence[Model]) -> Model:
    """One :class:`Model` whose array leaves are the members' leaves stacked on a leading batch axis."""
    models = list(models)
    if not models:
        raise ValueError("models must be a non-empty sequence of peridax.Model")
    for i, m in enumerate(models):
        if not isinstance(m, Model):
            raise TypeError(f"models[{i}] must be a peridax.Model, got {type(m).__name__}")
    first, shapes = jax.tree.structure(models[0]), [np.shape(x) for x in jax.tree.leaves(models[0])]
    for i, m in enumerate(models[1:], 1):
        if jax.tree.structure(m) != first or [np.shape(x) for x in jax.tree.leaves(m)] != shapes:  # type: ignore[operator]  # PyTreeDef has __ne__; jax's stub lacks it
            raise ValueError(
                f"models[{i}] differs from models[0] in its static configuration (grid, quadrature, stencil "
                "offsets, potential or influence family); build every member on one grid with one stencil_radius"
            )
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *models)


def sweep(
    models: Sequence[Model],
    u0: Float[ArrayLike, "... nx ny"],
    v0: Float[ArrayLike, "... nx ny"],
    *,
    dt: float | ArrayLike,
    steps: int,
    save_every: int = 1,
    save: Save = "u",
    devices: int | Sequence[Any] | None = None,
    uneven: str = "pad",
    chunk: int | None = None,
    memory_limit: float | None = None,
    allow_unstable: bool = False,
    throw: bool = True,
    **options: Any,
) -> Solution:
    """Run a batch of models (one grid, one stencil) in one compiled, ``vmap``-ped loop: ``simulate`` per member.

    Args:
        models: the members, built on one grid with one set of offsets (see :func:`stack_models`).
        u0, v0: initial displacement (m) and velocity (m/s), ``grid.shape`` (shared) or ``(batch, nx, ny)``.
        dt: time step in s, one for all or one per member, each ``<= stable_time_step()`` unless ``allow_unstable``.
        steps, save_every: as in :func:`peridax.simulate`.
        save: what each save keeps: ``"u"``, ``"uv"``, ``"norm"``, ``"energies"``, ``"state"`` (fields and
            energies, as :func:`peridax.simulate`) or a callable ``observe(u, v)``.
        devices: ``None`` (all visible), a count, or a list of devices; the batch axis is
            split across them with a ``Mesh`` / ``NamedSharding``.
        uneven: ``"pad"`` (repeat the last member until the device count divides the batch;
            the extra runs cost time and are dropped) or ``"error"`` (refuse).
        chunk: members ``vmap``-ped at once on each device, the chunks looped (``lax.map``; ``1``: a
            loop of single runs, no ``vmap``);
            ``None``: chosen by :func:`peridax.batch._memory.auto_chunk`: on a CPU the widest
            divisor of the batch of at least 8 members whose field (``chunk x nodes`` values) fits
            one core's L2 cache, else 1 (narrower ``vmap``-s measured faster or slower than a loop
            depending on the grid); on an accelerator the whole batch in one ``vmap``.
        memory_limit: bytes per device (default: what the device reports, or the host's
            available memory); a batch whose :func:`sweep_memory` exceeds it is refused before allocating.
        throw: raise :class:`peridax.RunError` when a member fails a health check (in a run of several
            processes, on every process: the members' health is gathered, the fields are not).
        options: the run options of :func:`peridax.simulate`, shared by every member: ``body_force``,
            ``boundary_displacement``, ``irreversible``, ``max_displacement``, ``max_energy_residual``,
            ``adjoint``, ``start_step``.

    Returns:
        A :class:`peridax.Solution` with a leading batch axis (``Solution.saved`` is what ``save`` kept).
    """
    models = list(models)
    return run_stacked(
        stack_models(models),
        len(models),
        u0,
        v0,
        dt=dt,
        steps=steps,
        save_every=save_every,
        save=save,
        devices=devices,
        uneven=uneven,
        chunk=chunk,
        memory_limit=memory_limit,
        allow_unstable=allow_unstable,
        throw=throw,
        **options,
    )


RUN_OPTIONS = (
    "body_force",
    "boundary_displacement",
    "irreversible",
    "max_displacement",
    "max_energy_residual",
    "adjoint",
    "start_step",
)


class _Shared(eqx.Module):
    """The run options every member of a batch shares (validated by :func:`peridax.integrate.prepare`)."""

    body: Any
    limits: Limits
    n0: Any
    collar_fn: Any  # a function, or an eqx.Module (its arrays traced)
    adjoint: AbstractAdjoint = eqx.field(static=True)


def run_stacked(stacked: Model, batch: int, u0, v0, *, throw=True, **kwargs) -> Solution:
    """:func:`sweep` for a model already stacked along a batch axis of length ``batch``."""
    _checks.flag("throw", throw)
    args = _prepare(stacked, batch, u0, v0, **kwargs)
    with args[-2].adjoint.serving("sweep"):  # args[-2]: the shared options
        sol = _run_batch(*args)
    sol = jax.tree.map(lambda x: x if x.shape[0] == batch else x[:batch], sol)  # padded members off
    if throw and jax.process_count() > 1 and _checks.is_concrete(sol.first_bad_step):
        # every process raises alike: the members' health gathered (a collective), the fields left spread
        eqx.tree_at(_health, sol, _sharding.gather(_health(sol))).raise_if_bad()
        return sol
    return report(sol, throw)


def _health(sol: Solution) -> tuple:
    """What :meth:`Solution.raise_if_bad` reads: per member, the first bad step, its check and value, and dt."""
    return sol.first_bad_step, sol.bad_check, sol.bad_value, sol.dt


def compiled_memory(models: Sequence[Model], u0, v0, **kwargs) -> int:
    """Bytes XLA allocates for the program :func:`sweep` runs (``memory_analysis()``: arguments + outputs + temporaries - aliases).

    Compiles (does not run) the sweep of ``models`` with the arguments of :func:`sweep`; what
    :func:`peridax.batch.sweep_memory` predicts is checked against it.
    """
    models = list(models)
    args = _prepare(stack_models(models), len(models), u0, v0, **kwargs)
    return xla_bytes(_run_batch.for_backend(jax.default_backend()).lower(*args).compile().compiled)


def _prepare(
    stacked,
    batch,
    u0,
    v0,
    *,
    dt,
    steps,
    save_every=1,
    save="u",
    devices=None,
    uneven="pad",
    chunk=None,
    memory_limit=None,
    allow_unstable=False,
    **options,
) -> tuple:
    """Check a sweep's arguments and its memory; return the arguments of :func:`_run_batch` (batch padded and sharded)."""
    unknown = sorted(set(options) - set(RUN_OPTIONS))
    if unknown:
        raise TypeError(f"sweep got unknown options {unknown}; the run options are {', '.join(RUN_OPTIONS)}")
    grid = stacked.grid
    steps, save_every = _checks.steps_and_saves(steps, save_every)
    save = check_save(save)
    _checks.choice("uneven", uneven, ("pad", "error"))
    _checks.flag("allow_unstable", allow_unstable)
    dtype = _checks.run_dtype({"u0": u0, "v0": v0})
    dt = _checks.time_step(dt, dtype, per_member=batch)
    first = jax.tree.map(lambda x: x[0] if eqx.is_array(x) else x, stacked)
    run = prepare(
        first,
        jnp.zeros(grid.shape, dtype),
        jnp.zeros(grid.shape, dtype),
        dt=jnp.max(jnp.asarray(dt)),
        steps=steps,
        save_every=save_every,
        options=RunOptions(allow_unstable=True, **options),
        path="sweep",
    )
    devices = _sharding.resolve_devices(devices)
    extra = (-batch) % len(devices)
    if extra and uneven == "error":
        raise ValueError(
            f"the batch of {batch} runs does not divide across {len(devices)} devices; "
            f"pass uneven='pad' (adds {extra} runs) or a batch that is a multiple of {len(devices)}"
        )
    per_device = (batch + extra) // len(devices)
    if chunk is None:
        chunk = auto_chunk(first, per_device, dtype, devices[0].platform)
    chunk = min(_checks.integer("chunk", chunk, minimum=1), per_device)
    irreversible = run.history0 is not None
    check_sweep_memory(  # before the batched fields are allocated
        stacked,
        per_device,
        steps=steps,
        save_every=save_every,
        save=save,
        dtype=dtype,
        chunk=chunk,
        irreversible=irreversible,
        memory=memory_limit,
        device=devices[0],
    )
    u0, v0 = (_batched(name, x, batch, grid.shape, dtype) for name, x in (("u0", u0), ("v0", v0)))
    dt = jnp.broadcast_to(jnp.asarray(dt, dtype), (batch,))
    if not allow_unstable:
        _checks.stable_step(dt, lambda: stable_steps(stacked), "sweep", reads=stacked, what="stable_time_step()")
    history0 = None if run.history0 is None else jnp.broadcast_to(run.history0, (batch, *run.history0.shape))
    shared = _Shared(run.body, run.limits, run.n0, options.get("boundary_displacement"), run.adjoint)
    args = jax.tree.map(lambda x: _pad_batch(x, extra), (stacked, u0, v0, dt, history0))
    args = _sharding.shard_batch(args, devices)
    return (*args[:4], steps, save_every, save, chunk, _sharding.batch_mesh(devices), shared, args[4])


@_compile.jit
def _run_batch(models, u0, v0, dt, steps, save_every, save, chunk, mesh, shared=None, history0=None):
    """``solve`` per member: chunks of ``chunk`` members ``vmap``-ped, the chunks looped, the batch sharded over ``mesh``."""
    shared = _Shared(None, Limits(None, None), jnp.asarray(0), None, AutodiffAdjoint()) if shared is None else shared

    def one(args):
        model, u0, v0, dt, hist = args
        return solve_model(
            model,
            u0,
            v0,
            dt,
            shared.body,
            shared.collar_fn,
            steps // save_every,
            save_every,
            shared.limits,
            hist,
            shared.n0,
            shared.adjoint,
            save,
        )

    def local(models, u0, v0, dt, hist):  # this device's members: chunks of `chunk` vmapped, the chunks looped
        # chunk 1: a plain loop over members, the single run's own program (no vmap of one, no copy of the inputs)
        return jax.lax.map(one, (models, u0, v0, dt, hist), batch_size=None if chunk == 1 else chunk)

    if mesh is None:
        return local(models, u0, v0, dt, history0)
    spec = _sharding.PartitionSpec("batch")
    return jax.shard_map(local, mesh=mesh, in_specs=(spec,) * 5, out_specs=spec, check_vma=False)(models, u0, v0, dt, history0)


def _batched(name, x, batch, shape, dtype):
    x = jnp.asarray(x, dtype)
    if x.shape == tuple(shape):
        return jnp.broadcast_to(x, (batch, *shape))
    if x.shape != (batch, *shape):
        raise ValueError(f"{name} must have shape {tuple(shape)} or {(batch, *shape)}, got {x.shape}")
    if _checks.is_concrete(x) and not bool(jnp.all(jnp.isfinite(x))):
        raise ValueError(f"{name} must be finite everywhere")
    return x


@_compile.jit
def stable_steps(stacked: Model):
    """``stable_time_step()`` of every member of a stacked model (compiled once per configuration)."""
    return jax.vmap(lambda m: m.stable_time_step())(stacked)


def _pad_batch(x, extra):
    if extra == 0 or not eqx.is_array(x):
        return x
    return jnp.concatenate([x, jnp.repeat(x[-1:], extra, axis=0)])
