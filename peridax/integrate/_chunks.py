"""A run in chunks: the compiled run of :func:`peridax.simulate` called once per save, each call continuing from the last state.

Chunk ``c`` covers steps ``c S .. (c + 1) S`` and is
``simulate(model, u_c, v_c, dt=dt, steps=S, save_every=S, start_step=c S)``. Every
chunk is a call of the same compiled function (the start step is traced), so a
run restarted at chunk ``c`` from the saved ``(u_c, v_c)`` computes bit for bit
what the uninterrupted chunked run computes. An irreversible run carries its
per-bond history from chunk to chunk (``Solution.history`` of one chunk is the
``history0`` of the next), so a restart needs the saved history too. The work integrals restart at zero
in each call; the host adds the total so far, so the saved series are the
run's, from ``t = 0``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .. import _checks
from ..model import Model
from . import _simulate as _integrate
from ._adjoints import AbstractAdjoint
from ._simulate import Solution


def simulate_chunks(
    model: Model,
    u0: ArrayLike,
    v0: ArrayLike,
    *,
    dt: float,
    chunks: int,
    steps_per_chunk: int,
    start_chunk: int = 0,
    work_so_far: tuple[float, float] = (0.0, 0.0),
    body_force: Callable[[Array, Array], Array] | ArrayLike | None = None,
    boundary_displacement: Callable[[Array, Array], Array] | None = None,
    irreversible: bool = False,
    history0: ArrayLike | None = None,
    allow_unstable: bool = False,
    throw: bool = True,
    max_displacement: float | None = None,
    max_energy_residual: float | None = _integrate.MAX_ENERGY_RESIDUAL,
    adjoint: str | AbstractAdjoint = "autodiff",
) -> Iterator[Solution]:
    """One :class:`Solution` per chunk, for chunks ``start_chunk .. chunks - 1`` (an iterator).

    Args:
        model, dt, body_force, boundary_displacement, allow_unstable, throw, max_displacement, adjoint:
            as for :func:`peridax.simulate`.
        u0, v0: the state at the start of chunk ``start_chunk`` (the initial data when 0).
        chunks: total number of chunks of the run (its number of saves after ``t = 0``), >= 1.
        steps_per_chunk: steps ``S`` between saves, >= 1.
        start_chunk: first chunk to run, ``0 <= start_chunk <= chunks`` (a restart continues from a saved chunk).
        work_so_far: ``(load_work, collar_work)`` (J) accumulated up to the start of ``start_chunk``.
        irreversible: carry the per-bond history across chunks (as for :func:`peridax.simulate`);
            each yielded Solution's ``history`` is the history at its chunk's end.
        history0: the per-bond history at the start of ``start_chunk`` (``None``: no bond broken).
        max_energy_residual: bound on each chunk's own energy balance (from the chunk's start,
            relative to the energy put in since then); default 1.0, ``None`` or ``math.inf``: off.

    Every argument is checked here, before the first chunk runs (``dt`` against
    ``model.stable_time_step()`` once, not in every chunk). Each yielded Solution holds
    the save at its chunk's end (the first, when ``start_chunk == 0``, also the save at
    ``t = 0``) with run-wide work integrals. A chunk that fails a health check raises
    :class:`peridax.RunError` naming the step (with ``throw=True``); the chunks before it
    have been yielded.
    """
    chunks = _checks.integer("chunks", chunks, minimum=1)
    steps_per_chunk = _checks.integer("steps_per_chunk", steps_per_chunk, minimum=1)
    start_chunk = _checks.integer("start_chunk", start_chunk, minimum=0)
    if start_chunk > chunks:
        raise ValueError(f"start_chunk must lie in [0, chunks] = [0, {chunks}], got {start_chunk}")
    if np.shape(work_so_far) != (2,):
        raise ValueError(f"work_so_far must be a pair (load_work, collar_work) in J, got shape {np.shape(work_so_far)}")
    _checks.finite("work_so_far", np.asarray(work_so_far, dtype=float))
    options = _integrate.RunOptions.of(locals(), start_step=start_chunk * steps_per_chunk)
    S = steps_per_chunk
    run = _integrate.prepare(model, u0, v0, dt=dt, steps=S, save_every=S, options=options, path="simulate_chunks")
    return _chunks(model, run, options, chunks, start_chunk, work_so_far)


def _chunks(model: Model, run: _integrate.Run, options, chunks: int, start: int, work_so_far) -> Iterator[Solution]:
    """The chunks of a validated run (``run`` from :func:`peridax.integrate._simulate.prepare`), each one compiled call."""
    S = run.save_every
    u, v, history = run.u0, run.v0, run.history0
    load_work, collar_work = work_so_far
    for c in range(start, chunks):  # chunk c continues from the state at step c S
        run = dataclasses.replace(run, u0=u, v0=v, history0=history, n0=jnp.asarray(c * S))
        sol = _integrate.execute(model, run, options)
        keep = slice(0, 2) if c == 0 else slice(1, 2)
        offsets = {"load_work": load_work, "collar_work": collar_work}
        sol = _map_saves(sol, lambda name, a: (a + jnp.asarray(offsets[name], a.dtype) if name in offsets else a)[keep])  # noqa: B023 (called within this iteration)
        assert (
            sol.load_work is not None and sol.collar_work is not None and sol.u is not None and sol.v is not None
        )  # save="state" keeps them
        load_work, collar_work = sol.load_work[-1], sol.collar_work[-1]
        u, v, history = sol.u[-1], sol.v[-1], sol.history
        yield sol


def concatenate(parts: list[Solution]) -> Solution:
    """One :class:`Solution` from consecutive chunks (time series joined; scalars from the last chunk)."""
    n = [p.t.shape[0] for p in parts]
    out = {}
    for f in dataclasses.fields(Solution):
        values = [getattr(p, f.name) for p in parts]
        if _is_series(values[0], n[0]):
            out[f.name] = jnp.concatenate(values)
        else:
            out[f.name] = values[-1]
    return Solution(**out)


def _is_series(a, n_saves: int) -> bool:
    return isinstance(a, (jax.Array, np.ndarray)) and a.ndim >= 1 and a.shape[0] == n_saves


def _map_saves(sol: Solution, fn: Callable[[str, Array], Array]) -> Solution:
    n = sol.t.shape[0]
    changes = {
        f.name: fn(f.name, getattr(sol, f.name)) for f in dataclasses.fields(Solution) if _is_series(getattr(sol, f.name), n)
    }
    return dataclasses.replace(sol, **changes)
