"""Short timed runs behind the advisor's predictions: the bond-update rate, the energy balance against dt, the crack tip."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._model import Model
from ..integrate._simulate import simulate


@dataclass(frozen=True)
class Pilot:
    """One pilot run: what it was for, its grid, ``m``, dt fraction, dtype, steps and wall time (s, compile included)."""

    purpose: str
    shape: tuple[int, int]
    m: int
    dt_fraction: float
    dtype: str
    steps: int
    wall_s: float


def run(setup, fraction: float, dtype: str, steps: int | None = None):
    """``simulate`` of a scene's ``setup`` at ``dt <= fraction * stable``, over the scene's duration (or ``steps`` steps).

    Returns ``(solution, steps, dt, wall_s)``; the wall time includes compilation.
    """
    kw = setup.simulate_kwargs()
    per_save = max(1, math.ceil(kw["dt"] * kw["steps"] / (setup.saves * fraction * setup.stable_time_step)))
    dt = kw["dt"] * kw["steps"] / (setup.saves * per_save)
    total = setup.saves * per_save if steps is None else steps
    kw.update(dt=dt, steps=total, save_every=per_save if steps is None else total)
    u0 = jnp.asarray(setup.u0, dtype)
    start = time.perf_counter()
    sol = jax.block_until_ready(simulate(setup.model, u0, jnp.zeros_like(u0), throw=False, **kw))
    return sol, total, dt, time.perf_counter() - start


def bond_rate(setup, dtype: str, steps: int = 100) -> tuple[float, Pilot]:
    """Bond updates per second (``nodes x offsets x steps / wall``) of a short run of ``setup``, after one compiling call."""
    run(setup, 0.9, dtype, steps)
    _, _, _, wall = run(setup, 0.9, dtype, steps)
    model = setup.model
    nodes, k = math.prod(model.grid.shape), len(model.offsets)
    return nodes * k * steps / wall, Pilot("rate", model.grid.shape, _ratio(model), 0.9, dtype, steps, wall)


def _ratio(model: Model) -> int:
    return int(round(float(model.material.horizon) / model.grid.spacing))


def energy_law(setup, fractions: tuple[float, float], dtype: str) -> tuple[float, float, list[Pilot]]:
    """Fit ``max |energy residual| = C dt^p`` to runs at two dt fractions; returns ``(C, p, pilots)``.

    Velocity Verlet's energy error is ``O(dt^2)`` for smooth dynamics; the fit measures ``p``
    (bond breaking can lower it) instead of assuming it.
    """
    points, pilots = [], []
    for f in fractions:
        sol, steps, dt, wall = run(setup, f, dtype)
        points.append((dt, max(float(jnp.max(jnp.abs(sol.energy_residual))), 1e-300)))
        pilots.append(Pilot("energy_balance", setup.model.grid.shape, _ratio(setup.model), f, dtype, steps, wall))
    (d1, r1), (d2, r2) = points
    p = math.log(r1 / r2) / math.log(d1 / d2)
    return r1 / d1**p, p, pilots


def tip_law(setups: tuple, fraction: float, dtype: str, origin, run_length: float, order: float = 1.0):
    """Richardson estimate of the crack tip error ``e(h) = C h^order`` from runs at two spacings; returns ``(C, pilots)``.

    ``C = D / (h1^order - h2^order)``, ``D`` the largest difference over time of the two runs' tip
    distances from ``origin`` over ``run_length`` (the tip moves by whole spacings: first order).
    """
    from ..fracture import track_crack

    tracks, pilots = [], []
    for setup in setups:
        model = setup.model
        sol, steps, _, wall = run(setup, fraction, dtype)
        track = track_crack(model, sol, origin=origin, collar=setup.boundary_displacement)
        tracks.append((np.asarray(track["t"]), np.hypot(*(np.asarray(track["tip"], np.float64) - np.asarray(origin)).T)))
        pilots.append(Pilot("crack_tip", model.grid.shape, _ratio(model), fraction, dtype, steps, wall))
    (t1, d1), (t2, d2) = tracks
    diff = float(np.max(np.abs(np.interp(t2, t1, d1) - d2))) / run_length
    h1, h2 = (s.model.grid.spacing for s in setups)
    return diff / (h1**order - h2**order), pilots
