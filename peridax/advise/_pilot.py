"""Short timed runs behind the advisor's predictions: the cost model (call, step, save), the energy balance against dt, the crack tip."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..experiments import track_crack
from ..integrate import simulate
from ..model import Model


@dataclass(frozen=True)
class Setting:
    """One run's settings: ``m = horizon / h``, grid shape, quadrature rule, ``dt / stable_time_step()``, dtype, steps."""

    m: int
    shape: tuple[int, int]
    quadrature: str
    dt_fraction: float
    dtype: str
    steps: int

    @classmethod
    def of(cls, model: Model, fraction: float, dtype: str, steps: int, **more):
        """The setting of a run of ``model`` (its ``m``, grid and rule) at ``fraction``, ``dtype`` and ``steps``."""
        nx, ny = model.grid.shape
        return cls(ratio(model), (nx, ny), model.quadrature, fraction, dtype, steps, **more)


def ratio(model: Model) -> int:
    """``m = horizon / h`` of ``model``, rounded."""
    return int(round(float(model.material.horizon) / model.grid.spacing))


@dataclass(frozen=True)
class Pilot(Setting):
    """One pilot run: its :class:`Setting`, what it was for and its wall time (s, compile included)."""

    purpose: str
    wall_s: float


@dataclass(frozen=True)
class Cost:
    """The measured cost model of one dtype: ``t = call_s + nodes x offsets x (steps + save_steps x saves) / rate``.

    ``call_s`` the fixed time of a call (s: dispatch, transfers); ``rate`` bond updates per second
    of a step; ``save_steps`` the time of one save (its energies and copy) in steps of the same grid.
    ``saves = steps / save_every`` (the save at step 0 counts in ``call_s``).
    """

    call_s: float
    rate: float
    save_steps: float

    def seconds(self, bonds: int, steps: int, saves: int) -> float:
        """Predicted wall time (s) of ``steps`` steps and ``saves`` saves of a model with ``bonds = nodes x offsets``."""
        return self.call_s + bonds * (steps + self.save_steps * saves) / self.rate


def fit_cost(samples, bonds: int) -> Cost:
    """The :class:`Cost` whose ``t = t_call + steps t_step + saves t_save`` fits ``samples`` ``[(steps, saves, wall_s)]`` best.

    Least squares over three or more calls whose ``(1, steps, saves)`` are independent (exact for
    three); ``rate = bonds / t_step``, ``save_steps = t_save / t_step``. A negative ``t_call`` or
    ``t_save`` (noise, on a loaded machine) is taken as 0.
    """
    a = np.array([(1.0, s, n) for s, n, _ in samples])
    if len(samples) < 3 or np.linalg.matrix_rank(a) < 3:
        raise ValueError(f"samples = {list(samples)!r}: need three calls with independent (1, steps, saves)")
    (t_call, t_step, t_save), *_ = np.linalg.lstsq(a, np.array([w for *_, w in samples], np.float64), rcond=None)
    if not t_step > 0:
        raise ValueError(f"samples = {list(samples)!r}: the fitted time per step {t_step:g} s is not positive")
    return Cost(max(float(t_call), 0.0), bonds / float(t_step), max(float(t_save), 0.0) / float(t_step))


def run(setup, fraction: float, dtype: str, steps: int | None = None, saves: int = 1):
    """``simulate`` of a scene's ``setup`` at ``dt <= fraction * stable``, over the scene's duration (or ``steps`` steps, ``saves`` saves).

    Returns ``(solution, steps, dt, wall_s)``; the wall time includes compilation.
    """
    kw = setup.simulate_kwargs()
    per_save = max(1, math.ceil(kw["dt"] * kw["steps"] / (setup.saves * fraction * setup.stable_time_step)))
    dt = kw["dt"] * kw["steps"] / (setup.saves * per_save)
    total = setup.saves * per_save if steps is None else steps
    kw.update(dt=dt, steps=total, save_every=per_save if steps is None else total // saves)
    u0 = jnp.asarray(setup.u0, dtype)
    start = time.perf_counter()
    sol = jax.block_until_ready(simulate(setup.model, u0, jnp.zeros_like(u0), throw=False, **kw))
    return sol, total, dt, time.perf_counter() - start


def bond_rates(
    setup, dtypes, steps: int = 100, saves: int = 10, seconds: float = 1.0, rounds: int = 5
) -> tuple[dict, list[Pilot]]:
    """The :class:`Cost` of each dtype from short runs of ``setup``: ``({dtype: cost}, pilots)``.

    Three calls per dtype, ``(steps, saves)`` = ``(n, 1)``, ``(2n, 1)``, ``(n, saves)`` (``saves`` divides ``n``), fitted by
    :func:`fit_cost`. After one compiling call each, the calls take turns for at least ``rounds``
    rounds and ``seconds``, and each call's time is its best: on a loaded machine one call's time is
    mostly the load's, and taking turns lets a burst fall on every call alike; past that, rounds go
    on (up to ``4 rounds``) while a dtype's ``2n`` steps are not slower than its ``n`` (if still so,
    that dtype's cost is the ``(2n, 1)`` call's rate alone, no fixed costs). A pilot's ``wall_s``
    is all its calls', compilation included (what the pilot took).
    """
    model, shapes = setup.model, ((steps, 1), (2 * steps, 1), (steps, saves))
    calls = [(d, n, k) for d in dtypes for n, k in shapes]
    spent = {c: run(setup, 0.9, *c)[3] for c in calls}
    best = dict.fromkeys(calls, math.inf)
    start, done, bonds = time.perf_counter(), 0, math.prod(model.grid.shape) * len(model.offsets)
    while done < rounds or time.perf_counter() - start < seconds or (not _ordered(best, dtypes, shapes) and done < 4 * rounds):
        for c in calls:
            wall = run(setup, 0.9, *c)[3]
            spent[c], best[c] = spent[c] + wall, min(best[c], wall)
        done += 1
    costs = {d: _fit_or_rate(best, d, shapes, bonds) for d in dtypes}
    pilots = [Pilot.of(model, 0.9, d, n, purpose=f"cost, {k} saves", wall_s=spent[d, n, k]) for d, n, k in calls]
    return costs, pilots


def _ordered(best: dict, dtypes, shapes) -> bool:
    """Whether each dtype's ``(2n, 1)`` call took longer than its ``(n, 1)`` one (else the fitted step time is not positive)."""
    return all(best[d, *shapes[1]] > best[d, *shapes[0]] for d in dtypes)


def _fit_or_rate(best: dict, dtype: str, shapes, bonds: int) -> Cost:
    """:func:`fit_cost` of ``dtype``'s calls, or where the load hid the step time, the ``(2n, 1)`` call's rate with no fixed costs."""
    if _ordered(best, (dtype,), shapes):
        return fit_cost([(n, k, best[dtype, n, k]) for n, k in shapes], bonds)
    (n, _), wall = shapes[1], best[dtype, *shapes[1]]
    return Cost(0.0, bonds * n / wall, 0.0)


def energy_law(setup, fractions: tuple[float, float], dtype: str) -> tuple[float, float, list[Pilot]]:
    """Fit ``max |energy residual| = C dt^p`` to runs at two dt fractions; returns ``(C, p, pilots)``.

    Velocity Verlet's energy error is ``O(dt^2)`` for smooth dynamics; the fit measures ``p``
    (bond breaking can lower it) instead of assuming it.
    """
    points, pilots = [], []
    for f in fractions:
        sol, steps, dt, wall = run(setup, f, dtype)
        points.append((dt, max(float(jnp.max(jnp.abs(sol.energy_residual))), 1e-300)))
        pilots.append(Pilot.of(setup.model, f, dtype, steps, purpose="energy_balance", wall_s=wall))
    (d1, r1), (d2, r2) = points
    p = math.log(r1 / r2) / math.log(d1 / d2)
    return r1 / d1**p, p, pilots


def tip_law(setups: tuple, fraction: float, dtype: str, origin, run_length: float) -> tuple[float, dict, list[Pilot]]:
    """Crack tip errors of three pilots at spacings ``h1 > h2 > h3``: Richardson for the finest, a bound for the others.

    ``D_ij = max_t |d_i(t) - d_j(t)| / run_length``, ``d_i`` the tip's distance from ``origin`` in
    pilot ``i``. The order ``p`` is the one the pilots show, ``D12 / D23 = (h1^p - h2^p) / (h2^p - h3^p)``,
    kept in [0.25, 2]: the tip moves by whole spacings (first order) and starts when the discrete
    ``G_c,h`` is reached (second order), so a larger ratio means that the errors peak at different
    times (``D12`` then is ``e1``, not ``e1 - e2``), not a faster convergence. The finest pilot's error
    is ``e3 = D23 / ((h2 / h3)^p - 1)`` and a coarser one's ``e_i = D_i3 + e3`` (the triangle
    inequality through the finest). Returns ``(p, {m: e}, pilots)``.
    """
    tracks, pilots = [], []
    for setup in setups:
        model = setup.model
        sol, steps, _, wall = run(setup, fraction, dtype)
        track = track_crack(model, sol, origin=origin, collar=setup.boundary_displacement)
        tracks.append((np.asarray(track["t"]), np.hypot(*(np.asarray(track["tip"], np.float64) - np.asarray(origin)).T)))
        pilots.append(Pilot.of(model, fraction, dtype, steps, purpose="crack_tip", wall_s=wall))
    p, errors = tip_errors(tracks, tuple(s.model.grid.spacing for s in setups), run_length)
    return p, dict(zip((pilot.m for pilot in pilots), errors)), pilots


def tip_errors(tracks, spacings, run_length: float) -> tuple[float, tuple[float, float, float]]:
    """The order ``p`` and errors ``(e1, e2, e3)`` of :func:`tip_law` from three tracks ``(t, d)`` at ``spacings`` ``h1 > h2 > h3``."""
    t = tracks[-1][0]
    d1, d2, d3 = (np.interp(t, *track) for track in tracks)
    h1, h2, h3 = spacings
    d12, d23, d13 = (float(np.max(np.abs(a - b))) / run_length for a, b in ((d1, d2), (d2, d3), (d1, d3)))
    p = _order(d12 / max(d23, 1e-300), h1, h2, h3)
    e3 = d23 / ((h2 / h3) ** p - 1)
    return p, (d13 + e3, d23 + e3, e3)


def _order(ratio: float, h1: float, h2: float, h3: float, low: float = 0.25, high: float = 2.0) -> float:
    """The ``p`` in ``[low, high]`` with ``(h1^p - h2^p) / (h2^p - h3^p) = ratio`` (bisection: the left side grows with ``p``)."""
    for _ in range(60):
        mid = (low + high) / 2
        low, high = (mid, high) if (h1**mid - h2**mid) / (h2**mid - h3**mid) < ratio else (low, mid)
    return (low + high) / 2
