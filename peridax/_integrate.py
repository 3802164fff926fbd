r"""Explicit dynamics ``rho u_tt = F(u) + b`` by velocity Verlet under ``lax.scan`` (PHYSICS.md §1, §5).

One step, with ``a = (F(u, g(t)) + b(t)) / rho`` carried from the last one:

    v_{n+1/2} = v_n + dt/2 a_n,   u_{n+1} = u_n + dt v_{n+1/2},
    a_{n+1}   = (F(u_{n+1}, g_{n+1}) + b_{n+1}) / rho,   v_{n+1} = v_{n+1/2} + dt/2 a_{n+1}.

Energy bookkeeping (all in J per unit thickness):
``E(t) = rho/2 ||v||^2 + PD_h(u, g) - int b u`` changes only by the work of
the loading, ``dE/dt = dPD_h/dg . g_t - int b_t u``. The two work integrals
are accumulated each step by second-order rules,
``int b_t u dt ~ sum h^2 (b_{n+1} - b_n) . (u_n + u_{n+1}) / 2`` and
``int dPD/dg . g_t dt ~ sum (R_n + R_{n+1}) / 2 . (g_{n+1} - g_n)`` with the
collar reaction ``R = dPD_h/dg``, so the residual
``E(t) - E(0) + int int b_t u - W_collar`` is the integrator's own error,
``O(dt^2)`` and bounded (velocity Verlet is symplectic).
"""

from __future__ import annotations

from typing import Callable, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from . import _checks
from ._model import Model

BodyForce = Union[None, ArrayLike, Callable[[Array, Array], Array]]


class RunError(RuntimeError):
    """A run went bad (non-finite state); the message names the first bad step and its time."""


class Solution(eqx.Module):
    """Saved states and energies of a run; every field has a leading time axis ``(n_saves, ...)``.

    Saves are at steps ``0, save_every, 2 save_every, ..., steps`` (the initial state included).
    """

    t: Float[Array, " n"]
    u: Float[Array, "n nx ny"]
    v: Float[Array, "n nx ny"]
    kinetic: Float[Array, " n"]  # rho/2 h^2 sum_D v^2
    potential: Float[Array, " n"]  # PD_h(u, g(t))
    work: Float[Array, " n"]  # h^2 sum_D b u
    load_work: Float[Array, " n"]  # int_0^t int b_t u dx dt
    collar_work: Float[Array, " n"]  # int_0^t dPD_h/dg . g_t dt
    dt: Float[Array, ""]
    first_bad_step: Int[Array, ""]  # first step whose state is not finite; -1 when healthy

    @property
    def total_energy(self) -> Float[Array, " n"]:
        """``E(t) = kinetic + potential - work``."""
        return self.kinetic + self.potential - self.work

    @property
    def energy_scale(self) -> Float[Array, ""]:
        """Largest of kinetic, strain and load energies over the run: what the residual is relative to."""
        parts = jnp.stack([self.kinetic, jnp.abs(self.potential), jnp.abs(self.work), jnp.abs(self.load_work), jnp.abs(self.collar_work)])
        return jnp.maximum(jnp.max(parts), jnp.finfo(self.kinetic.dtype).tiny)

    @property
    def energy_residual(self) -> Float[Array, " n"]:
        """``(E(t) - E(0) + int_0^t int b_t u - W_collar(t)) / energy_scale``: zero for exact dynamics."""
        balance = self.total_energy - self.total_energy[0] + self.load_work - self.collar_work
        return balance / self.energy_scale

    @property
    def healthy(self) -> Array:
        return self.first_bad_step < 0


def simulate(
    model: Model,
    u0: Float[ArrayLike, "nx ny"],
    v0: Float[ArrayLike, "nx ny"],
    *,
    dt: float | Array,
    steps: int,
    save_every: int = 1,
    body_force: BodyForce = None,
    boundary_displacement: Callable[[Array, Array], Array] | None = None,
    allow_unstable: bool = False,
    throw: bool = True,
    start_step: int = 0,
) -> Solution:
    """Integrate ``rho u_tt = F(u) + b(t, x)`` with velocity Verlet for ``steps`` steps of ``dt``.

    Args:
        model: the discrete :class:`Model`.
        u0, v0: initial displacement (m) and velocity (m/s), shape ``grid.shape``.
        dt: time step in s, ``0 < dt <= model.stable_time_step()`` unless ``allow_unstable``.
        steps: number of steps, >= 1.
        save_every: steps between saves; must divide ``steps``.
        body_force: ``None``, an array ``(nx, ny)`` (constant in time), or a callable
            ``b(t, x)`` of time and node positions ``(nx, ny, 2)``, in N/m^3 (force per unit area).
        boundary_displacement: for ``"dirichlet"`` grids, a callable ``g(t, x)`` giving the
            collar's displacement at positions ``model.collar_coordinates()``; zero when ``None``.
        allow_unstable: permit ``dt`` above the stable step (for stability studies).
        throw: raise :class:`RunError` when the state becomes non-finite, naming the step;
            with ``throw=False`` the step is in ``Solution.first_bad_step``.
        start_step: index ``n0 >= 0`` of the first step, so that time runs as ``t = (n0 + n) dt``
            (loads, saves and reported steps included): a run continued from the state at
            step ``n0`` computes exactly what the run that got there would (chunked runs, restarts).
            Traced, so changing it does not recompile.

    Returns:
        A :class:`Solution` with saves at steps ``0, save_every, ..., steps``.
    """
    _validate(model, u0, v0, dt, steps, save_every, body_force, boundary_displacement, allow_unstable)
    start_step = _checks.integer("start_step", start_step, minimum=0)
    dtype = jnp.result_type(u0, v0, float)
    u0, v0 = jnp.asarray(u0, dtype), jnp.asarray(v0, dtype)
    body = body_force if (body_force is None or callable(body_force)) else jnp.asarray(body_force, dtype)
    n0 = jnp.asarray(start_step)
    sol = _run(model, u0, v0, jnp.asarray(dt, dtype), body, boundary_displacement, steps // save_every, save_every, n0)
    return _report(sol, throw)


def _validate(model, u0, v0, dt, steps, save_every, body_force, boundary_displacement, allow_unstable):
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    shape = model.grid.shape
    _checks.field("u0", u0, shape)
    _checks.field("v0", v0, shape)
    _checks.positive("dt", dt)
    steps = _checks.integer("steps", steps, minimum=1)
    save_every = _checks.integer("save_every", save_every, minimum=1)
    if steps % save_every:
        raise ValueError(f"save_every must divide steps; got steps={steps}, save_every={save_every}")
    if body_force is not None and not callable(body_force):
        _checks.field("body_force", body_force, shape)
    if boundary_displacement is not None:
        if model.grid.boundary != "dirichlet":
            raise ValueError(f"boundary_displacement needs a 'dirichlet' grid; this grid is {model.grid.boundary!r}")
        if not callable(boundary_displacement):
            raise TypeError("boundary_displacement must be a callable g(t, x) returning the collar's displacement")
    if not allow_unstable and _checks.is_concrete((model, dt)):
        stable = float(model.stable_time_step())
        if float(dt) > stable * (1.0 + 1e-9):
            raise ValueError(
                f"dt = {float(dt):.6g} s exceeds model.stable_time_step() = {stable:.6g} s; "
                f"use dt <= {stable:.6g} or pass allow_unstable=True"
            )


class _State(eqx.Module):
    u: Array
    v: Array
    a: Array
    b: Array | None  # body force at the current time (callable loads only)
    g: Array | None  # collar displacement at the current time (moving collars only)
    reaction: Array | None  # dPD_h/dg at the current state (moving collars only)
    load_work: Array
    collar_work: Array
    first_bad: Array


def _run(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, n0) -> Solution:
    return _run_jit(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, n0)


@eqx.filter_jit
def _run_jit(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, n0) -> Solution:
    dtype, h2 = u0.dtype, model.grid.cell_area
    rho = model.material.density.astype(dtype)
    in_body = None if not model.grid.is_masked else jnp.asarray(model.grid.mask)
    x = model.grid.coordinates().astype(dtype)
    xc = model.collar_coordinates().astype(dtype)

    def load(t):
        if body is None:
            return None
        return jnp.asarray(body(t, x), dtype) if callable(body) else body

    def collar(t):
        return None if collar_fn is None else jnp.asarray(collar_fn(t, xc), dtype)

    def force_and_reaction(u, g):
        if collar_fn is None:
            return model.force(u), None
        du, dg = jax.grad(model.energy, argnums=(0, 1))(u, g)
        return -du / h2, dg

    def acceleration(force, b):
        a = force if b is None else force + b
        a = a / rho
        return a if in_body is None else jnp.where(in_body, a, 0.0)

    def step(state: _State, n):
        t1 = (n0 + n + 1).astype(dtype) * dt
        v_half = state.v + 0.5 * dt * state.a
        u1 = state.u + dt * v_half
        b1, g1 = (load(t1) if callable(body) else None), collar(t1)
        force, reaction = force_and_reaction(u1, g1)
        a1 = acceleration(force, b1 if callable(body) else body)
        v1 = v_half + 0.5 * dt * a1
        load_work, collar_work = state.load_work, state.collar_work
        if b1 is not None:
            load_work = load_work + 0.5 * h2 * jnp.sum(_on_body(b1 - state.b, in_body) * (state.u + u1))
        if g1 is not None:
            collar_work = collar_work + 0.5 * jnp.sum((state.reaction + reaction) * (g1 - state.g))
        finite = jnp.all(jnp.isfinite(u1)) & jnp.all(jnp.isfinite(a1))
        first_bad = jnp.where((state.first_bad < 0) & ~finite, n0 + n + 1, state.first_bad)
        return _State(u1, v1, a1, b1, g1, reaction, load_work, collar_work, first_bad), None

    def observe(state: _State, n):
        t = (n0 + n).astype(dtype) * dt
        b = load(t)
        g = state.g if collar_fn is not None else None
        kinetic = 0.5 * rho * h2 * jnp.sum(_on_body(state.v, in_body) ** 2)
        work = jnp.zeros((), dtype) if b is None else h2 * jnp.sum(_on_body(b * state.u, in_body))
        return (t, state.u, state.v, kinetic, model.energy(state.u, g), work, state.load_work, state.collar_work)

    @jax.checkpoint
    def chunk(state: _State, c):
        steps = c * save_every + jnp.arange(save_every)
        state, _ = jax.lax.scan(step, state, steps)
        return state, observe(state, (c + 1) * save_every)

    t0 = n0.astype(dtype) * dt
    g0 = collar(t0)
    b0 = load(t0)
    f0, r0 = force_and_reaction(u0, g0)
    zero = jnp.zeros((), dtype)
    state = _State(u0, v0, acceleration(f0, b0), b0 if callable(body) else None, g0, r0, zero, zero, jnp.asarray(-1))
    first = observe(state, jnp.asarray(0))
    state, rest = jax.lax.scan(chunk, state, jnp.arange(n_chunks))
    t, u, v, kinetic, potential, work, load_work, collar_work = jax.tree.map(
        lambda a, b: jnp.concatenate([a[None], b]), first, rest
    )
    return Solution(t, u, v, kinetic, potential, work, load_work, collar_work, dt, state.first_bad)


def _on_body(a: Array, in_body: Array | None) -> Array:
    return a if in_body is None else jnp.where(in_body, a, 0.0)


def _report(sol: Solution, throw: bool) -> Solution:
    if not throw:
        return sol
    if not _checks.is_concrete(sol.first_bad_step):
        return eqx.error_if(sol, sol.first_bad_step >= 0, "peridax.simulate: the run went non-finite (see Solution.first_bad_step)")
    step = int(sol.first_bad_step)
    if step >= 0:
        raise RunError(
            f"the run went non-finite at step {step} (t = {step * float(sol.dt):.6g} s); reduce dt "
            "(see model.stable_time_step()) or the loading, or pass throw=False to inspect the Solution"
        )
    return sol
