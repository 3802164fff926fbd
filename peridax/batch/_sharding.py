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
The arithmetic of every kept node is that of the single-device run. Run health
is checked on each slab at every step and combined across slabs once, after the
last step (:func:`_first_over_slabs`): the two halo messages are all a step sends
(a save of the norm adds one sum).

**Several processes and hosts.** :func:`peridax.batch.initialize` (``jax.distributed``)
in every process, before any other JAX call, makes ``jax.devices()`` list the devices of
all processes; the functions here then use them like local ones. Every process passes the
same inputs (each places its own slices of them, :func:`place`); a decomposed run's
result is gathered to every process, a sweep's with :func:`gather`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import Array

from .. import _checks, _compile
from ..integrate import (
    CHECKS,
    FIELDS_PER_SAVE,
    AutodiffAdjoint,
    FieldTerm,
    Health,
    Rigid,
    RunOptions,
    Solution,
    prepare,
    report,
    solve,
)
from ..model import Grid, Model, check_run_memory


def resolve_devices(devices: int | Sequence[Any] | None) -> list:
    """The devices to use: ``None`` (all visible), a count (the first ones) or an explicit list."""
    visible = jax.devices()
    if devices is None:
        return list(visible)
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        if not 1 <= devices <= len(visible):
            raise ValueError(f"devices must be between 1 and the {len(visible)} visible devices, got {devices}")
        return list(visible[:devices])
    devices = list(devices)  # type: ignore[arg-type]  # a bool is no count: list(True) raises TypeError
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
    mesh = batch_mesh(devices)
    assert mesh is not None  # more than one device
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    return jax.tree.map(lambda x: place(x, sharding) if eqx.is_array(x) else x, tree)


def place(x, sharding: NamedSharding) -> Array:
    """``x`` (the same on every process) laid out by ``sharding``: each process puts its own devices' slices.

    One process: ``jax.device_put``. Several: ``jax.make_array_from_callback`` from the local
    copy (``device_put`` would first all-gather ``x`` to check that the processes agree).
    """
    if jax.process_count() == 1:
        return jax.device_put(x, sharding)
    local = np.asarray(x)
    return jax.make_array_from_callback(local.shape, sharding, lambda index: local[index])


def gather(tree):
    """Every array leaf of ``tree`` whole on this process (``process_allgather`` of those spread over several).

    A no-op in one process. In a run of several, every process must call it (it is a collective).
    """
    from jax.experimental import multihost_utils

    def whole(x):
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return x
        return jnp.asarray(multihost_utils.process_allgather(x, tiled=True))

    return jax.tree.map(whole, tree)


DECOMPOSED_SAVES = ("u", "uv", "norm")


def simulate_decomposed(
    model: Model,
    u0,
    v0,
    *,
    dt,
    steps: int,
    save_every: int = 1,
    save: str = "u",
    devices: int | Sequence[Any] | None = None,
    allow_unstable: bool = False,
    throw: bool = True,
    max_displacement: float | None = None,
    start_step: int = 0,
    **unsupported: Any,
):
    """One run of ``model`` split across ``devices`` by slabs along x with halo exchange (``shard_map``).

    The stepper of :func:`peridax.simulate` over a halo-exchanged force term. Run health is that of
    the whole grid: each slab records its own first failed check, and the run reports the earliest
    over the slabs (the first step, then the first check of that step, then the largest value), as a
    check on the whole fields would. The rigid-motion split of periodic grids is global too.

    Args:
        model: a periodic or a Dirichlet model (zero collar), without a mask; its notch is cut
            on every slab (the bonds of its rows, also those reaching into a neighbour's).
        u0, v0, dt, steps, save_every, allow_unstable, throw, max_displacement, start_step: as in
            :func:`peridax.simulate`.
        save: ``"u"``, ``"uv"`` or ``"norm"`` (callables and energies cannot be split across devices).
        devices: ``None`` (all visible), a count, or a list; their number must divide ``nx``
            and leave at least ``model.pad`` rows per slab.
        unsupported: the other options of :func:`peridax.simulate` (``body_force``,
            ``boundary_displacement``, ``irreversible``, ``max_energy_residual``, ``adjoint``,
            ``history0``) are refused by name.
    Returns:
        A :class:`peridax.Solution` (``saved`` as asked), equal to the single-device run to round-off;
        whole on every process of a run of several (:func:`peridax.batch.initialize`).
    """
    _checks.refuse(
        "simulate_decomposed",
        {k: (None if v == "autodiff" or isinstance(v, AutodiffAdjoint) else v) for k, v in unsupported.items()},
        (),
        "a slab's force is the model's own kernel on a zero-collar or periodic extended slab, with no loads, "
        "bond history or energies; use simulate or sweep",
    )
    grid, p = model.grid, model.pad
    if grid.boundary not in ("periodic", "dirichlet") or grid.is_masked:
        raise ValueError(
            f"simulate_decomposed supports periodic and dirichlet grids without a mask; got {grid.boundary!r}"
            + (" with a mask (a slab carries no part of a mask)" if grid.is_masked else "")
            + "; use simulate or sweep"
        )
    _checks.choice("save", save, DECOMPOSED_SAVES)
    devices = resolve_devices(devices)
    n, nx = len(devices), grid.shape[0]
    if nx % n or nx // n < p:
        raise ValueError(
            f"grid.shape[0] = {nx} must split into {n} slabs of equal height >= the stencil width {p} "
            f"(nx divisible by the device count); use {n} devices with nx a multiple of {n}, or fewer devices"
        )
    options = RunOptions(
        allow_unstable=allow_unstable,
        throw=throw,
        max_displacement=max_displacement,
        max_energy_residual=None,  # the slabs keep no energies, so this path has no energy alarm
        start_step=start_step,
    )
    run = prepare(model, u0, v0, dt=dt, steps=steps, save_every=save_every, options=options, path="simulate_decomposed")
    # the whole result lands on every process (gather): the run's memory as one device's
    check_run_memory(grid, run.u0.dtype.itemsize, run.n_saves, FIELDS_PER_SAVE[save])
    slab = _slab_model(model, nx // n)
    mesh = Mesh(np.asarray(devices), ("x",))
    fields = NamedSharding(mesh, PartitionSpec("x", None))
    rigid = _rigid(model, run.u0, run.v0) if grid.boundary == "periodic" else None  # on the whole fields, as simulate
    u0, v0 = (place(a, fields) for a in (run.u0, run.v0))
    intact = model.bonds.intact  # the notch's bonds (K, nx, ny), each slab its rows
    intact = None if intact is None else place(intact, NamedSharding(mesh, PartitionSpec(None, "x", None)))
    t, u, v, observed, health = _decomposed(
        slab, u0, v0, intact, run.dt, mesh, p, run.n_saves, run.save_every, save, run.limits, run.n0, rigid
    )
    sol = Solution(
        t=t,
        dt=run.dt,
        first_bad_step=health.step,
        bad_check=health.check,
        bad_value=health.value,
        u=u,
        v=v,
        observed=observed,
        kept=save,
    )
    return report(gather(sol), throw)


class HaloTerm(FieldTerm):
    """The slab model's force on a slab extended by ``pad`` rows from each neighbour (``ppermute``); global reductions."""

    slab: Model
    pad: int = eqx.field(static=True)
    to_right: tuple = eqx.field(static=True)
    to_left: tuple = eqx.field(static=True)
    in_body = None

    @property
    def cell_area(self) -> float:
        return self.slab.grid.cell_area

    def density(self, dtype) -> Array:
        return self.slab.material.density.astype(dtype)

    def evaluate(self, u: Array, g: Array | None, history: Array | None) -> tuple[Array, None]:
        p, rows = self.pad, u.shape[0]
        below = jax.lax.ppermute(u[-p:], "x", list(self.to_right))  # my last rows are my right neighbour's left halo
        above = jax.lax.ppermute(u[:p], "x", list(self.to_left))
        return self.slab.force(jnp.concatenate([below, u, above]))[p : p + rows], None

    def potential(self, u: Array, g: Array | None, history: Array | None) -> Array:
        raise ValueError("simulate_decomposed saves no energies")

    def total(self, x: Array) -> Array:
        return jax.lax.psum(jnp.sum(x), "x")

    def peak(self, x: Array) -> Array:
        """The slab's own maximum: run health per slab, combined after the run (:func:`_first_over_slabs`)."""
        return jnp.max(x)


def _first_over_slabs(health: Health) -> Health:
    """The run's first failed check from each slab's: the earliest step, its first check, the largest value.

    A check on the whole fields at step ``s`` fails where it fails on some slab, and flags the
    non-finite state (check 1) before the displacement bound (check 2); the bound's value is the
    maximum over all slabs, which is that of the slabs that failed it. Four reductions, once a run.
    """
    never = jnp.iinfo(health.step.dtype).max
    step = jax.lax.pmin(jnp.where(health.step < 0, never, health.step), "x")
    at_step = health.step == step
    check = jax.lax.pmin(jnp.where(at_step, health.check, jnp.iinfo(health.check.dtype).max), "x")
    failed = at_step & (health.check == check)
    # a non-finite value (inf or NaN) survives a sum; XLA's max across devices may drop a NaN
    nonfinite = jax.lax.psum(jnp.where(failed, health.value, 0), "x")
    largest = jax.lax.pmax(jnp.where(failed, health.value, -jnp.inf), "x")
    value = jnp.where(check == CHECKS.index("non-finite state"), nonfinite, largest)
    healthy = step == never  # every slab still holds its initial (-1, 0, 0)
    return Health(
        jnp.where(healthy, health.step, step),
        jnp.where(healthy, health.check, check),
        jnp.where(healthy, health.value, value),
    )


def _slab_model(model: Model, rows: int) -> Model:
    """The model on one slab extended by ``pad`` rows each side, with the full model's offsets and areas.

    Without the notch: each slab's part of it is set in :func:`_decomposed` (:func:`_with_notch`).
    """
    g, p = model.grid, model.pad
    grid = Grid((rows + 2 * p, g.shape[1]), g.spacing, g.boundary)
    slab = Model(model.material, grid, model.quadrature)
    if not np.array_equal(slab.offsets, model.offsets):  # the model was built with a larger stencil_radius
        slab = Model(model.material, grid, model.quadrature, stencil_radius=p)
    return eqx.tree_at(lambda s: s.area, slab, model.area)


@_compile.jit
def _rigid(model: Model, u0: Array, v0: Array) -> Rigid:
    """The rigid motion simulate splits off, from the whole (unsharded) fields."""
    return Rigid.of(jnp.asarray(model.grid.mask), u0, v0)


def _with_notch(slab: Model, intact: Array | None, p: int) -> Model:
    """``slab`` with the notch's bonds of its rows, ``intact`` ``(K, rows, ny)`` from the whole model's field.

    A bond is kept or cut by the whole model's rule (:func:`peridax.model._segments.cut_bonds`) at its
    origin node, so a bond reaching into a neighbour's slab (or across a periodic seam) is cut
    as in the single run. The ``p`` halo rows on either side are left intact: their force is discarded.
    """
    if intact is None:
        return slab
    extended = jnp.pad(intact, ((0, 0), (p, p), (0, 0)), constant_values=True)
    return eqx.tree_at(lambda s: s.bonds.intact, slab, extended, is_leaf=lambda x: x is None)


@_compile.jit
def _decomposed(slab, u0, v0, intact, dt, mesh, p, n_saves, save_every, save, limits, n0, rigid):
    n = mesh.devices.size
    ring = slab.grid.boundary == "periodic"
    to_right = tuple((i, (i + 1) % n) for i in range(n) if ring or i + 1 < n)
    to_left = tuple((i, (i - 1) % n) for i in range(n) if ring or i > 0)

    def run(u, v, intact, rigid):
        term = HaloTerm(_with_notch(slab, intact, p), p, to_right, to_left)
        sol = solve(term, u, v, dt, n_saves=n_saves, save_every=save_every, save=save, limits=limits, n0=n0, rigid=rigid)
        return sol.t, sol.u, sol.v, sol.observed, _first_over_slabs(Health(sol.first_bad_step, sol.bad_check, sol.bad_value))

    spec, whole = PartitionSpec(None, "x", None), PartitionSpec()
    out = (whole, spec, spec if save == "uv" else None, whole if save == "norm" else None, whole)
    fields, bonds = PartitionSpec("x", None), PartitionSpec(None, "x", None)
    in_specs = (fields, fields, bonds, whole)
    return jax.shard_map(run, mesh=mesh, in_specs=in_specs, out_specs=out, check_vma=False)(u0, v0, intact, rigid)
