"""The velocity-Verlet loop shared by sweeps, decomposed runs and the local reference, and its saves."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from . import _checks
from ._integrate import RunError

SAVES = ("u", "uv", "norm")
Save = Union[str, Callable[[Array, Array], Any]]


class SweepResult(eqx.Module):
    """Saves of a batch of runs; leaves have shape ``(batch, n_saves, ...)`` (no batch axis for single runs).

    ``saved`` is ``u`` (``"u"``), ``(u, v)`` (``"uv"``), the L2 norm of ``u`` (``"norm"``)
    or the pytree of the caller's ``observe(u, v)``, at steps ``0, save_every, ..., steps``.
    """

    t: Float[Array, "batch n"]
    saved: Any
    first_bad_step: Int[Array, " batch"]  # -1 for a healthy run


@dataclasses.dataclass(frozen=True)
class _Fields:
    both: bool

    def __call__(self, u, v):
        return (u, v) if self.both else u


@dataclasses.dataclass(frozen=True)
class _Norm:
    cell_area: float

    def __call__(self, u, v):
        return jnp.sqrt(self.cell_area * jnp.sum(u * u))


def observer(save: Save, cell_area: float) -> Callable[[Array, Array], Any]:
    """The hashable ``observe(u, v)`` of a save request (static under ``jit``)."""
    if callable(save):
        return save
    _checks.choice("save", save, SAVES)
    return _Norm(float(cell_area)) if save == "norm" else _Fields(save == "uv")


def verlet(force, density, u0, v0, dt, steps: int, save_every: int, observe):
    """Velocity Verlet for ``rho u_tt = force(u)`` (the arithmetic of :func:`peridax.simulate`).

    Iteration ``n`` evaluates ``a_n = force(u_n) / rho``, completes ``v_n = v_{n-1/2} + dt/2 a_n``
    and drifts ``u_{n+1} = u_n + dt (v_n + dt/2 a_n)``, so the force appears once in the
    compiled program. Returns ``(saves, first_bad_step)``: ``observe(u, v)`` at steps
    ``0, save_every, ..., steps`` on a leading axis, and the first step whose state is
    not finite (-1 if none).
    """

    def iteration(carry, n):
        u, v_half, kept, bad = carry
        a = force(u) / density
        v = jnp.where(n == 0, v_half, v_half + 0.5 * dt * a)
        finite = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(a))
        kept = jax.tree.map(lambda new, old: jnp.where(n % save_every == 0, new, old), (u, v), kept)
        v_half = v + 0.5 * dt * a
        return (u + dt * v_half, v_half, kept, jnp.where((bad < 0) & ~finite, n, bad))

    def chunk(carry, c):
        def body(carry, n):  # past the last step (the final chunk) nothing is left to do
            return jax.lax.cond(n <= steps, iteration, lambda carry, n: carry, carry, n), None

        carry, _ = jax.lax.scan(body, carry, c * save_every + jnp.arange(save_every))
        return carry, observe(*carry[2])

    carry = (u0, v0, (u0, v0), jnp.asarray(-1))
    carry, saves = jax.lax.scan(chunk, carry, jnp.arange(steps // save_every + 1))
    return saves, carry[3]


def report(result: SweepResult) -> SweepResult:
    """Raise :class:`peridax.RunError` naming the first member that went non-finite (under a trace: ``error_if``)."""
    if not _checks.is_concrete(result.first_bad_step):
        return eqx.error_if(result, jnp.any(result.first_bad_step >= 0), "peridax.sweep: a member went non-finite")
    bad = np.asarray(result.first_bad_step)
    if np.any(bad >= 0):
        i = int(np.flatnonzero(bad >= 0)[0])
        raise RunError(f"member {i} of the sweep went non-finite at step {int(bad[i])}; reduce dt or the loading, "
                       "or pass throw=False to inspect the SweepResult")
    return result
