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

Run health travels in the scan carry as a :class:`_Health` (first bad step,
which check, the quantity) and surfaces once, at the end. Checked each step:
a non-finite state (one reduction of ``|u| + |v|``) and, when asked,
``max |u| > max_displacement``; each save: ``|energy residual| > max_energy_residual``, from
the energies computed there anyway. Unused bounds are static switches.

Round-off: on periodic and free grids the energy depends on differences of
``u`` only, so the scan carries ``u - c(t)`` and ``v - c'``, with ``c(t)`` the
rigid motion of the initial mean displacement and velocity over ``D``
(``c'' = 0``, so the deviation obeys the same equation exactly). A large
rigid offset then costs no precision in ``eta = u(y) - u(x)``.
"""

from __future__ import annotations

from typing import Callable, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from . import _adjoint, _checks, _compile, _irreversible
from ._model import Model

BodyForce = Union[None, ArrayLike, Callable[[Array, Array], Array]]


class RunError(RuntimeError):
    """A run went bad; the message names the first bad step, its time and the quantity that failed."""


# what Solution.bad_check means: index into this tuple
CHECKS = ("healthy", "non-finite state", "max_displacement", "max_energy_residual")

# how reverse mode goes through the force (peridax._adjoint)
ADJOINTS = ("autodiff", "symmetric")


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
    first_bad_step: Int[Array, ""]  # first step that failed a check; -1 when healthy
    bad_check: Int[Array, ""] = eqx.field(default=0, converter=jnp.asarray)  # index into CHECKS
    bad_value: Float[Array, ""] = eqx.field(default=0.0, converter=jnp.asarray)  # the quantity that failed
    dissipated: Float[Array, " n"] | None = None  # energy dissipated by broken bonds (irreversible runs)
    history: Array | None = None  # final per-bond history (K, nx, ny) (irreversible runs)

    @property
    def total_energy(self) -> Float[Array, " n"]:
        """``E(t) = kinetic + potential - work`` (``+ dissipated`` for irreversible runs)."""
        total = self.kinetic + self.potential - self.work
        return total if self.dissipated is None else total + self.dissipated

    @property
    def energy_scale(self) -> Float[Array, ""]:
        """Largest of kinetic, strain and load energies over the run: what the residual is relative to."""
        return _energy_scale(self.kinetic, self.potential, self.work, self.load_work, self.collar_work, self.dissipated)

    @property
    def energy_residual(self) -> Float[Array, " n"]:
        """``(E(t) - E(0) + int_0^t int b_t u - W_collar(t)) / energy_scale``: zero for exact dynamics."""
        balance = self.total_energy - self.total_energy[0] + self.load_work - self.collar_work
        return balance / self.energy_scale

    @property
    def healthy(self) -> Array:
        """True where no check failed (one entry per member of a batched run)."""
        return self.first_bad_step < 0

    def raise_if_bad(self) -> Solution:
        """Raise :class:`RunError` naming each bad member's first bad step, time and quantity; else return self."""
        shape = np.shape(self.first_bad_step)
        steps = np.asarray(self.first_bad_step).ravel()
        bad = np.flatnonzero(steps >= 0)
        if bad.size == 0:
            return self
        checks, values, dts = (np.broadcast_to(np.asarray(a), shape).ravel() for a in (self.bad_check, self.bad_value, self.dt))
        lines = [
            (f"member {tuple(int(j) for j in np.unravel_index(i, shape))}: " if shape else "")
            + _describe(int(steps[i]), float(steps[i] * dts[i]), int(checks[i]), float(values[i]))
            for i in bad
        ]
        raise RunError(
            "peridax.simulate: " + "; ".join(lines) + ". Reduce dt (see model.stable_time_step()) or the loading, "
            "or pass throw=False to inspect the Solution"
        )


def _describe(step: int, time: float, check: int, value: float) -> str:
    what = {
        1: f"the state is not finite (max |u| + |v| = {value})",
        2: f"max |u| = {value:.6g} m passed max_displacement",
        3: f"the energy residual {value:.6g} passed max_energy_residual",
    }[check]
    return f"the run went bad at step {step} (t = {time:.6g} s): {what}"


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
    max_displacement: float | None = None,
    max_energy_residual: float | None = None,
    irreversible: bool = False,
    start_step: int = 0,
    adjoint: str = "autodiff",
    history0: ArrayLike | None = None,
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
        throw: raise :class:`RunError` at the end when a check failed, naming the first bad
            step, its time and the quantity; with ``throw=False`` they are in
            ``Solution.first_bad_step``, ``bad_check`` (index into ``CHECKS``) and ``bad_value``,
            per member under ``vmap`` (``Solution.raise_if_bad()`` raises later). Under an
            outer ``jit``/``vmap`` a failure raises through ``eqx.error_if``.
        max_displacement: optional bound on ``max |u|`` (m), checked every step.
        max_energy_residual: optional bound on ``|energy_residual|`` (relative to the energy
            scale up to that save), checked at every save: the step named is the first save past it.
        irreversible: carry a per-bond history so that bonds past critical stay softened
            (:mod:`peridax._irreversible`); ``Solution.dissipated`` and ``Solution.history`` are set.
        start_step: index ``n0 >= 0`` of the first step, so that time runs as ``t = (n0 + n) dt``
            (loads, saves and reported steps included): a run continued from the state at
            step ``n0`` computes exactly what the run that got there would (chunked runs, restarts).
            Traced, so changing it does not recompile.
        history0: initial per-bond history ``kappa`` ``(K, nx, ny)`` of an irreversible run
            (``Solution.history`` of the run that got to ``u0``); zero (no bond broken) when ``None``.
            Needs ``irreversible=True``.
        adjoint: how reverse mode goes through the force: ``"autodiff"`` (JAX's own rules;
            forward and reverse mode) or ``"symmetric"`` (reverse mode only: the cotangent of each
            force evaluation is a forward-mode product, since ``dF/du`` is symmetric; see
            :mod:`peridax._adjoint`; gradients 1.9-2.0x cheaper, ``benchmarks/gradient.py``). Runs with a moving collar or
            ``irreversible=True`` differentiate their force by ``"autodiff"`` either way.

    Returns:
        A :class:`Solution` with saves at steps ``0, save_every, ..., steps``.
    """
    _validate(model, u0, v0, dt, steps, save_every, body_force, boundary_displacement, allow_unstable)
    for name, flag in (("allow_unstable", allow_unstable), ("throw", throw), ("irreversible", irreversible)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    start_step = _checks.integer("start_step", start_step, minimum=0)
    _checks.choice("adjoint", adjoint, ADJOINTS)
    dtype = jnp.result_type(u0, v0, float)
    u0, v0 = jnp.asarray(u0, dtype), jnp.asarray(v0, dtype)
    history0 = _initial_history(model, history0, irreversible, dtype)
    body = body_force if (body_force is None or callable(body_force)) else jnp.asarray(body_force, dtype)
    limits = _Limits.make(max_displacement, max_energy_residual, dtype)
    sol = _run(model, u0, v0, jnp.asarray(dt, dtype), body, boundary_displacement, steps // save_every, save_every, limits, history0, jnp.asarray(start_step), adjoint)
    return _report(sol, throw)


def _initial_history(model: Model, history0, irreversible, dtype) -> Array | None:
    """The run's initial per-bond history: ``history0``, zeros for an irreversible run without one, else None."""
    if history0 is None:
        return jnp.zeros((len(model.offsets),) + model.grid.shape, dtype) if irreversible else None
    if not irreversible:
        raise ValueError("history0 is the per-bond history of an irreversible run; pass irreversible=True with it")
    _checks.field("history0", history0, (len(model.offsets),) + model.grid.shape)
    _checks.finite("history0", history0, minimum=0.0)
    return jnp.asarray(history0, dtype)


def _validate(model, u0, v0, dt, steps, save_every, body_force, boundary_displacement, allow_unstable):
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    shape = model.grid.shape
    _checks.field("u0", u0, shape)
    _checks.field("v0", v0, shape)
    _checks.positive("dt", dt)
    _checks.scalar("dt", dt)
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


class _Limits(eqx.Module):
    """What run health checks: ``enabled`` (non-finite state) and the optional bounds (static switches)."""

    displacement: Array | None
    energy: Array | None
    enabled: bool = eqx.field(static=True, default=True)

    @staticmethod
    def make(max_displacement, max_energy_residual, dtype) -> _Limits:
        for name, bound in (("max_displacement", max_displacement), ("max_energy_residual", max_energy_residual)):
            if bound is not None:
                _checks.positive(name, bound)
        return _Limits(*(None if b is None else jnp.asarray(b, dtype) for b in (max_displacement, max_energy_residual)))


class _Health(eqx.Module):
    """The first failed check: step (-1 while healthy), which one (index into ``CHECKS``), the quantity."""

    step: Array
    check: Array
    value: Array

    def flag(self, bad: Array, step: Array, check: int, value: Array) -> _Health:
        new = bad & (self.step < 0)
        return _Health(jnp.where(new, step, self.step), jnp.where(new, check, self.check), jnp.where(new, value, self.value))

    def after_step(self, limits: _Limits, u: Array, v: Array, step: Array, full: Callable[[Array], Array]) -> _Health:
        """``u``, ``v``: the carried state; ``full(u)`` the displacement (for the bound only)."""
        if not limits.enabled:
            return self
        u, v = jax.lax.stop_gradient((u, v))  # a diagnostic: no reverse pass through the checks
        size = jnp.max(jnp.abs(u) + jnp.abs(v))  # one reduction: inf or NaN in either propagates
        health = self.flag(~jnp.isfinite(size), step, 1, size)
        if limits.displacement is None:
            return health
        peak = jnp.max(jnp.abs(full(u)))
        return health.flag(peak > limits.displacement, step, 2, peak)

    def after_save(self, limits: _Limits, residual: Array, step: Array) -> _Health:
        if limits.energy is None:
            return self
        residual = jax.lax.stop_gradient(residual)
        return self.flag(jnp.abs(residual) > limits.energy, step, 3, residual)


class _Rigid(eqx.Module):
    """Rigid motion ``c(n) = mean u0 + n dt mean v0`` over ``D``, carried apart from the deviation."""

    displacement: Array
    velocity: Array

    @staticmethod
    def of(model: Model, u0: Array, v0: Array) -> _Rigid | None:
        if model.grid.boundary == "dirichlet":  # the collar pins u: no invariance under u -> u + c
            return None
        mask = jnp.asarray(model.grid.mask)
        mean = lambda a: jnp.sum(jnp.where(mask, a, 0.0)) / jnp.sum(mask)
        return _Rigid(mean(u0), mean(v0))

    def at(self, n: Array, dt: Array) -> Array:
        return self.displacement + n.astype(dt.dtype) * dt * self.velocity


class _State(eqx.Module):
    u: Array
    v: Array
    a: Array
    b: Array | None  # body force at the current time (callable loads only)
    g: Array | None  # collar displacement at the current time (moving collars only)
    reaction: Array | None  # dPD_h/dg at the current state (moving collars only)
    load_work: Array
    collar_work: Array
    health: _Health
    history: Array | None = None  # per-bond history (irreversible runs only)


def _run(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, limits, history0, n0, adjoint) -> Solution:
    return _run_jit(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, limits, history0, n0, adjoint)


@_compile.jit
def _run_jit(model, u0, v0, dt, body, collar_fn, n_chunks, save_every, limits, history0, n0, adjoint) -> Solution:
    """Steps ``n`` count from this call's start; times and reported steps are offset by ``n0``."""
    dtype, h2 = u0.dtype, model.grid.cell_area
    rigid = _Rigid.of(model, u0, v0)

    def full(u, n):  # the displacement from the carried deviation
        return u if rigid is None else u + rigid.at(n, dt)

    rho = model.material.density.astype(dtype)
    in_body = None if not model.grid.is_masked else jnp.asarray(model.grid.mask)
    x = model.grid.coordinates().astype(dtype)
    model_force = _adjoint.force_function(model, adjoint)
    xc = model.collar_coordinates().astype(dtype)

    def load(t):
        if body is None:
            return None
        return jnp.asarray(body(t, x), dtype) if callable(body) else body

    def collar(t):
        return None if collar_fn is None else jnp.asarray(collar_fn(t, xc), dtype)

    def force_and_reaction(u, g, hist=None):
        if hist is not None:
            if collar_fn is None:
                return _irreversible.force(model, u, None, hist), None
            du, dg = jax.grad(_irreversible.energy, argnums=(1, 2))(model, u, g, hist)
            return -du / h2, dg
        if collar_fn is None:
            return model_force(u), None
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
        hist1 = None if state.history is None else _irreversible.update_history(model, u1, g1, state.history)
        force, reaction = force_and_reaction(u1, g1, hist1)
        a1 = acceleration(force, b1 if callable(body) else body)
        v1 = v_half + 0.5 * dt * a1
        load_work, collar_work = state.load_work, state.collar_work
        if b1 is not None:
            load_work = load_work + 0.5 * h2 * jnp.sum(_on_body(b1 - state.b, in_body) * (full(state.u, n) + full(u1, n + 1)))
        if g1 is not None:
            collar_work = collar_work + 0.5 * jnp.sum((state.reaction + reaction) * (g1 - state.g))
        health = state.health.after_step(limits, u1, v1, n0 + n + 1, lambda u: full(u, n + 1))
        return _State(u1, v1, a1, b1, g1, reaction, load_work, collar_work, health, hist1), None

    def observe(state: _State, n):
        t = (n0 + n).astype(dtype) * dt
        b, u = load(t), full(state.u, n)
        v = state.v if rigid is None else state.v + rigid.velocity
        g = state.g if collar_fn is not None else None
        kinetic = 0.5 * rho * h2 * jnp.sum(_on_body(v, in_body) ** 2)
        work = jnp.zeros((), dtype) if b is None else h2 * jnp.sum(_on_body(b * u, in_body))
        if state.history is None:
            return (t, u, v, kinetic, model.energy(state.u, g), work, state.load_work, state.collar_work, None)
        potential = _irreversible.energy(model, state.u, g, state.history)
        dissipated = _irreversible.dissipated(model, state.history)
        return (t, u, v, kinetic, potential, work, state.load_work, state.collar_work, dissipated)

    @jax.checkpoint
    def chunk(carry, c):
        state, (energy0, scale) = carry  # E(0) and the energy scale so far
        steps = c * save_every + jnp.arange(save_every)
        state, _ = jax.lax.scan(step, state, steps)
        saved = observe(state, (c + 1) * save_every)
        if limits.energy is not None:
            scale = jnp.maximum(scale, _energy_scale(*saved[3:]))
            residual = (_total_energy(saved) - energy0 + saved[6] - saved[7]) / scale
            state = eqx.tree_at(lambda s: s.health, state, state.health.after_save(limits, residual, n0 + (c + 1) * save_every))
        return (state, (energy0, scale)), saved

    t0 = n0.astype(dtype) * dt
    g0 = collar(t0)
    b0 = load(t0)
    if rigid is not None:
        u0, v0 = u0 - rigid.displacement, v0 - rigid.velocity
    hist0 = None if history0 is None else _irreversible.update_history(model, u0, g0, history0)
    f0, r0 = force_and_reaction(u0, g0, hist0)
    zero = jnp.zeros((), dtype)
    healthy = _Health(jnp.asarray(-1), jnp.asarray(0), zero)
    state = _State(u0, v0, acceleration(f0, b0), b0 if callable(body) else None, g0, r0, zero, zero, healthy, hist0)
    first = observe(state, jnp.asarray(0))
    energy0 = (_total_energy(first), _energy_scale(*first[3:]))
    (state, _), rest = jax.lax.scan(chunk, (state, energy0), jnp.arange(n_chunks))
    t, u, v, kinetic, potential, work, load_work, collar_work, dissipated = jax.tree.map(
        lambda a, b: jnp.concatenate([a[None], b]), first, rest
    )
    h = state.health
    return Solution(t, u, v, kinetic, potential, work, load_work, collar_work, dt, h.step, h.check, h.value, dissipated, state.history)


def _total_energy(saved: tuple) -> Array:
    """``kinetic + potential - work (+ dissipated)`` from the tuple ``observe`` returns."""
    kinetic, potential, work, dissipated = saved[3], saved[4], saved[5], saved[8]
    return kinetic + potential - work + (0.0 if dissipated is None else dissipated)


def _energy_scale(kinetic, potential, work, load_work, collar_work, dissipated=None):
    parts = [kinetic, potential, work, load_work, collar_work] + ([] if dissipated is None else [dissipated])
    return jnp.maximum(jnp.max(jnp.abs(jnp.stack(parts))), jnp.finfo(kinetic.dtype).tiny)


def _on_body(a: Array, in_body: Array | None) -> Array:
    return a if in_body is None else jnp.where(in_body, a, 0.0)


def _report(sol: Solution, throw: bool) -> Solution:
    if not throw:
        return sol
    if not _checks.is_concrete((sol.first_bad_step, sol.bad_check, sol.bad_value, sol.dt)):  # under jit, vmap or grad
        messages = [f"peridax.simulate: the run went bad ({c}); pass throw=False to see the step" for c in CHECKS[1:]]
        return eqx.branched_error_if(sol, sol.first_bad_step >= 0, jnp.clip(sol.bad_check - 1, 0, 2), messages)
    return sol.raise_if_bad()
