r"""The one velocity-Verlet stepper of peridax: ``init``/``step`` over a force term, saves, run health (docs/physics.md §5).

One step, with ``a = (F(u, g(t)) + b(t)) / rho`` carried from the last one:

    v_{n+1/2} = v_n + dt/2 a_n,   u_{n+1} = u_n + dt v_{n+1/2},
    a_{n+1}   = (F(u_{n+1}, g_{n+1}) + b_{n+1}) / rho,   v_{n+1} = v_{n+1/2} + dt/2 a_{n+1}.

The force term (:class:`peridax.integrate._terms.ModelTerm` for a :class:`Model` with its body
force, collar and bond history; a halo-exchanged term for slabs; the local wave
equation) owns ``F``, the loads and whatever state they carry; this module owns the
loop, the work integrals, the saves and run health. A *save request* says what is kept
every ``save_every`` steps: ``"state"`` (``u``, ``v`` and the energies), ``"energies"``,
``"u"``, ``"uv"``, ``"norm"`` (``||u||_L2 = (h^2 sum u^2)^(1/2)``) or a callable
``observe(u, v) -> pytree``. Energies are computed at saves only when kept or checked.

Energy bookkeeping (J per unit thickness): ``E(t) = rho/2 ||v||^2 + PD_h(u, g) - int b u``
changes only by the work of the loading; ``int b_t u dt ~ sum h^2 (b_{n+1} - b_n) .
(u_n + u_{n+1}) / 2`` and ``int dPD/dg . g_t dt ~ sum (R_n + R_{n+1}) / 2 . (g_{n+1} - g_n)``
(collar reaction ``R = dPD_h/dg``) are accumulated each step, so the residual
``E(t) - E(0) + int int b_t u - W_collar`` is the integrator's own ``O(dt^2)`` error.

Run health travels in the carry as a :class:`Health` (first bad step, which check, the
quantity) and surfaces once, at the end. Checked each step: a non-finite state (one
reduction of ``|u| + |v|``) and, when asked, ``max |u| > max_displacement``; each save:
``not |energy residual| <= max_energy_residual`` (a NaN residual fails it), the residual relative to
the energy put in so far (:func:`peridax.integrate._solution.put_in`), which a runaway cannot inflate.

Round-off: on periodic and free grids the energy depends on differences of ``u`` only,
so the loop carries ``u - c(t)`` and ``v - c'``, with ``c(t)`` the rigid motion of the
initial mean displacement and velocity over ``D`` (``c'' = 0``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .. import _checks
from . import _reversible
from ._solution import Solution, initial_input, put_in

# the save kinds, and the (nx, ny) fields each save of that kind keeps (the memory estimates read it)
FIELDS_PER_SAVE = {"state": 2, "energies": 0, "u": 1, "uv": 2, "norm": 0}
SAVES = tuple(FIELDS_PER_SAVE)
Save = str | Callable[[Array, Array], Any]


def check_save(save: Save) -> Save:
    """Raise unless ``save`` is one of :data:`SAVES` or a callable ``observe(u, v)``."""
    return save if callable(save) else _checks.choice("save", save, SAVES)


def keeps_energies(save: Save) -> bool:
    return save in ("state", "energies")


class Limits(eqx.Module):
    """What run health checks: ``enabled`` (non-finite state) and the optional bounds (static switches)."""

    displacement: Array | None
    energy: Array | None
    enabled: bool = eqx.field(static=True, default=True)

    @staticmethod
    def make(max_displacement, max_energy_residual, dtype) -> Limits:
        """Each bound ``None`` or ``math.inf`` (off) or a finite number > 0."""
        bounds = [
            _bound(name, b) for name, b in (("max_displacement", max_displacement), ("max_energy_residual", max_energy_residual))
        ]
        displacement, energy = (None if b is None else jnp.asarray(b, dtype) for b in bounds)
        return Limits(displacement, energy)


# the default bound on |energy residual| (relative to the energy put in; docs/stability.md)
MAX_ENERGY_RESIDUAL = 1.0


def _bound(name: str, bound):
    """``bound`` checked: ``None`` when off (``None`` or ``+inf``), else a finite scalar > 0."""
    if bound is None:
        return None
    _checks.scalar(name, bound)
    if _checks.is_concrete(bound) and np.isposinf(_checks._real(name, bound)):
        return None
    _checks.positive(name, bound)
    return bound


class Health(eqx.Module):
    """The first failed check: step (-1 while healthy), which one (index into ``CHECKS``), the quantity."""

    step: Array
    check: Array
    value: Array

    def flag(self, bad: Array, step: Array, check: int, value: Array) -> Health:
        new = bad & (self.step < 0)
        return Health(jnp.where(new, step, self.step), jnp.where(new, check, self.check), jnp.where(new, value, self.value))

    def after_step(self, limits: Limits, term, u: Array, v: Array, step: Array, full: Callable[[Array], Array]) -> Health:
        """``u``, ``v``: the carried state; ``full(u)`` the displacement (for the bound only)."""
        if not limits.enabled:
            return self
        u, v = jax.lax.stop_gradient((u, v))  # a diagnostic: no reverse pass through the checks
        size = term.peak(jnp.abs(u) + jnp.abs(v))  # one reduction: inf or NaN in either propagates
        health = self.flag(~jnp.isfinite(size), step, 1, size)
        if limits.displacement is None:
            return health
        peak = term.peak(jnp.abs(full(u)))
        return health.flag(peak > limits.displacement, step, 2, peak)

    def after_save(self, limits: Limits, residual: Array, step: Array) -> Health:
        if limits.energy is None:
            return self
        residual = jax.lax.stop_gradient(residual)
        return self.flag(~(jnp.abs(residual) <= limits.energy), step, 3, residual)


class Rigid(eqx.Module):
    """Rigid motion ``c(n) = mean u0 + n dt mean v0`` over ``D``, carried apart from the deviation."""

    displacement: Array
    velocity: Array

    @staticmethod
    def of(mask: Array, u0: Array, v0: Array) -> Rigid:
        mean = lambda a: jnp.sum(jnp.where(mask, a, 0.0)) / jnp.sum(mask)
        return Rigid(mean(u0), mean(v0))

    def at(self, n: Array, dt: Array) -> Array:
        return self.displacement + n.astype(dt.dtype) * dt * self.velocity


class State(eqx.Module):
    u: Array
    v: Array
    a: Array
    b: Array | None  # body force at the current time (callable loads only)
    g: Array | None  # collar displacement at the current time (moving collars only)
    reaction: Array | None  # dPD_h/dg at the current state (moving collars only)
    load_work: Array
    collar_work: Array
    health: Health
    history: Array | None = None  # per-bond history (irreversible runs only)


def on_body(a: Array, in_body: Array | None) -> Array:
    return a if in_body is None else jnp.where(in_body, a, 0.0)


class Stepper(eqx.Module):
    """Velocity Verlet over ``term``: :meth:`init` makes the state at step ``n0``, :meth:`step` advances it one ``dt``."""

    term: Any
    dt: Array
    n0: Array
    limits: Limits
    rigid: Rigid | None

    def full(self, u: Array, n: Array) -> Array:
        """The displacement at step ``n`` (of this call) from the carried deviation."""
        return u if self.rigid is None else u + self.rigid.at(n, self.dt)

    def time(self, n: Array) -> Array:
        return (self.n0 + n).astype(self.dt.dtype) * self.dt

    def acceleration(self, force: Array, b: Array | None) -> Array:
        a = force if b is None else force + b
        a = a / self.term.density(force.dtype)
        return on_body(a, self.term.in_body)

    def init(self, u0: Array, v0: Array, history0: Array | None) -> State:
        term, t0 = self.term, self.time(jnp.asarray(0))
        g0, b0 = term.collar(t0), term.load(t0)
        if self.rigid is not None:
            u0, v0 = u0 - self.rigid.displacement, v0 - self.rigid.velocity
        hist0 = None if history0 is None else term.update_history(u0, g0, history0)
        f0, r0 = term.evaluate(u0, g0, hist0)
        zero = jnp.zeros((), u0.dtype)
        healthy = Health(jnp.asarray(-1), jnp.asarray(0), zero)
        return State(u0, v0, self.acceleration(f0, b0), b0 if term.moving_load else None, g0, r0, zero, zero, healthy, hist0)

    def step(self, state: State, n: Array) -> State:
        """From step ``n`` to ``n + 1`` (of this call): one force evaluation."""
        term, dt = self.term, self.dt
        t1 = self.time(n + 1)
        v_half = state.v + 0.5 * dt * state.a
        u1 = state.u + dt * v_half
        b1, g1 = (term.load(t1) if term.moving_load else None), term.collar(t1)
        hist1 = None if state.history is None else term.update_history(u1, g1, state.history)
        force, reaction = term.evaluate(u1, g1, hist1)
        a1 = self.acceleration(force, b1 if term.moving_load else term.load(t1))
        v1 = v_half + 0.5 * dt * a1
        load_work, collar_work = state.load_work, state.collar_work
        h2 = term.cell_area
        if b1 is not None:
            load_work = load_work + 0.5 * h2 * term.total(
                on_body(b1 - state.b, term.in_body) * (self.full(state.u, n) + self.full(u1, n + 1))
            )
        if g1 is not None:
            collar_work = collar_work + 0.5 * jnp.sum((state.reaction + reaction) * (g1 - state.g))
        health = state.health.after_step(self.limits, term, u1, v1, self.n0 + n + 1, lambda u: self.full(u, n + 1))
        return State(u1, v1, a1, b1, g1, reaction, load_work, collar_work, health, hist1)

    def energies(self, state: State, n: Array, u: Array, v: Array) -> tuple:
        """``(kinetic, potential, work, load_work, collar_work, dissipated)`` at step ``n``."""
        term = self.term
        h2, rho, b = term.cell_area, term.density(u.dtype), term.load(self.time(n))
        kinetic = 0.5 * rho * h2 * term.total(on_body(v, term.in_body) ** 2)
        work = jnp.zeros((), u.dtype) if b is None else h2 * term.total(on_body(b * u, term.in_body))
        potential = term.potential(state.u, state.g, state.history)
        dissipated = None if state.history is None else term.dissipated(state.history)
        return (kinetic, potential, work, state.load_work, state.collar_work, dissipated)

    def observe(self, state: State, n: Array, save: Save) -> tuple:
        """``(t, u, v, energies, observed)`` at step ``n``, each ``None`` where ``save`` does not keep it."""
        u, v = self.full(state.u, n), state.v if self.rigid is None else state.v + self.rigid.velocity
        energies = self.energies(state, n, u, v) if (keeps_energies(save) or self.limits.energy is not None) else None
        if callable(save):
            observed = save(u, v)
        elif save == "norm":
            observed = jnp.sqrt(self.term.cell_area * self.term.total(u * u))
        else:
            observed = None
        fields = (u if save in ("state", "u", "uv") else None, v if save in ("state", "uv") else None)
        return (self.time(n), *fields, energies, observed)


def _total(energies: tuple) -> Array:
    kinetic, potential, work, _, _, dissipated = energies
    return kinetic + potential - work + (0.0 if dissipated is None else dissipated)


def solve(
    term,
    u0: Array,
    v0: Array,
    dt: Array,
    *,
    n_saves: int,
    save_every: int,
    save: Save = "state",
    limits: Limits,
    history0: Array | None = None,
    n0: Array | None = None,
    rigid: Rigid | None = None,
) -> Solution:
    """Run ``n_saves * save_every`` steps from ``(u0, v0)`` at step ``n0``; saves at steps ``n0 + k save_every``.

    Traceable (``jit``, ``vmap``, ``grad``, ``shard_map``); validation is the wrappers' job.
    """
    stepper = Stepper(term, dt, jnp.asarray(0) if n0 is None else n0, limits, rigid)
    reversible = getattr(term, "adjoint", None) is not None and term.adjoint.steps_back  # peridax.integrate._reversible

    def chunk(carry, c):
        state, (energy0, start, running) = carry  # E(0), what the run started with, the work done so far
        if reversible:
            state = _reversible.advance(stepper, state, c * save_every, save_every)
        else:
            state, _ = jax.lax.scan(lambda s, n: (stepper.step(s, n), None), state, c * save_every + jnp.arange(save_every))
        saved = stepper.observe(state, (c + 1) * save_every, save)
        if limits.energy is not None:
            energies = saved[3]
            running, scale = put_in(start, running, energies)
            residual = (_total(energies) - energy0 + energies[3] - energies[4]) / scale
            state = eqx.tree_at(
                lambda s: s.health, state, state.health.after_save(limits, residual, stepper.n0 + (c + 1) * save_every)
            )
        return (state, (energy0, start, running)), saved

    state = stepper.init(u0, v0, history0)
    first = stepper.observe(state, jnp.asarray(0), save)
    energy0 = (None,) * 3 if first[3] is None else (_total(first[3]), initial_input(*first[3][:3]), jnp.zeros_like(first[3][0]))
    (state, _), rest = jax.lax.scan(chunk if reversible else jax.checkpoint(chunk), (state, energy0), jnp.arange(n_saves))
    t, u, v, energies, observed = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)
    kept = (
        dict(zip(("kinetic", "potential", "work", "load_work", "collar_work", "dissipated"), energies))
        if keeps_energies(save)
        else {}
    )
    h = state.health
    return Solution(
        t=t,
        dt=dt,
        first_bad_step=h.step,
        bad_check=h.check,
        bad_value=h.value,
        u=u,
        v=v,
        history=state.history,
        observed=observed,
        kept=save,
        **kept,
    )
