r"""Irreversible bonds (off by default): a bond that passed its critical stretch stays softened.

The paper's model has no memory. This extension carries, per bond, the largest strain
``s = eta^2 / r`` reached beyond critical, ``kappa`` (0 while the bond never passed
``s_c = rbar^2``). A bond with ``kappa > 0`` unloads and reloads along the secant of the
softening branch, ``f'(kappa) s`` for ``s <= kappa``, and follows ``f`` again past ``kappa``:

    e(s; kappa) = f'(kappa) s                  (s <= kappa),
                  f(s) - D(kappa)              (s >  kappa),   D(kappa) = f(kappa) - kappa f'(kappa),

continuous with a continuous slope, so the force is ``-grad`` of the stored energy for a
fixed history. Raising ``kappa`` to the current ``s`` (after each step) moves ``D(kappa)``
from stored to dissipated energy (``D`` grows with ``kappa``: ``D' = -kappa f'' > 0``), so
``kinetic + stored + dissipated - work`` is conserved up to the integrator's error.
History arrays are ``(K, nx, ny)``, like the diagnostics' per-bond arrays.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array

from ._model import Model, _as_field, cast_floating


def bond_stretches(model: Model, u: Array, collar: Array | None) -> Array:
    """``s = eta^2 / r`` of every bond, ``(K, nx, ny)``, by the bond layer's scan over the stencil."""
    bonds = model.bonds
    U = bonds.padded(u, collar)
    centre = bonds.centre(U)

    def stretch(shifted, r):
        eta = shifted - centre
        return eta * eta / r

    return bonds.per_bond(stretch, (U,), (jnp.asarray(bonds.length, u.dtype),))


def update_history(model: Model, u: Array, collar: Array | None, history: Array) -> Array:
    """``kappa <- max(kappa, s)`` where ``s > rbar^2`` (the bond is past critical), else unchanged."""
    u = _as_field(u)
    s_c = (model.material.potential.rbar**2).astype(u.dtype)
    s = bond_stretches(model, u, collar)
    return jnp.maximum(history, jnp.where(s > s_c, s, 0.0))


def energy(model: Model, u: Array, collar: Array | None, history: Array) -> Array:
    """Stored energy ``h^2 sum c_io w_o e(s_io; kappa_io)`` in J for a fixed history."""
    u = _as_field(u)
    pot = cast_floating(model.material.potential, u.dtype)

    def bond(eta, w_o, inv_r, kappa, factor):
        s = eta * eta * inv_r
        term = jnp.where((kappa > 0) & (s <= kappa), pot.d1(kappa) * s, pot(s) - bond_dissipation(pot, kappa))
        return w_o * term * factor

    return model.grid.cell_area * jnp.sum(_bond_sum(model, u, collar, history, bond, energy=True))


def force(model: Model, u: Array, collar: Array | None, history: Array) -> Array:
    """Force per unit area ``-grad energy / h^2 = 4 sum_o w_o e'(s; kappa) eta / r`` in Pa/m."""
    u = _as_field(u)
    pot = cast_floating(model.material.potential, u.dtype)

    def bond(eta, w_o, inv_r, kappa, factor):
        s = eta * eta * inv_r
        slope = jnp.where((kappa > 0) & (s <= kappa), pot.d1(kappa), pot.d1(s))
        return (4.0 * w_o * inv_r) * slope * eta * factor

    return _bond_sum(model, u, collar, history, bond, energy=False)


def _bond_sum(model: Model, u: Array, collar: Array | None, history: Array, bond, *, energy: bool) -> Array:
    """The bond layer's fused sum with the history and the kernel's masks (product taken per bond) as per-bond fields."""
    bonds = model.bonds
    w = cast_floating(model.weights, u.dtype)
    inv_length, *intact = bonds.per_offset(u.dtype)

    def masked(eta, w_o, inv_r, kappa, *factors):
        factor = jnp.ones((), u.dtype)
        for f in factors:
            factor = factor * f
        return bond(eta, w_o, inv_r, kappa, factor)

    per_offset = (w, inv_length, jnp.asarray(history, u.dtype)) + tuple(intact)
    total = bonds.sum((bonds.padded(u, collar),), masked, per_offset, bonds.masks(u.dtype, energy=energy))
    return bonds.restrict(total)


def bond_dissipation(pot, kappa: Array) -> Array:
    return jnp.where(kappa > 0, pot(kappa) - kappa * pot.d1(kappa), 0.0)


def dissipated(model: Model, history: Array) -> Array:
    """Energy dissipated by the broken bonds, ``h^2 sum c_io w_o D(kappa_io)`` in J."""
    pot, w = cast_floating((model.material.potential, model.weights), history.dtype)
    factor = model.bonds.factors(history.dtype, energy=True)
    return model.grid.cell_area * jnp.sum(w[:, None, None] * factor * bond_dissipation(pot, history))


def bond_history(solution) -> Array:
    """The final per-bond history ``kappa`` ``(K, nx, ny)`` of an irreversible run (for the diagnostics' ``history=``)."""
    if getattr(solution, "history", None) is None:
        raise ValueError(
            "this run carried no bond history (it was reversible); run simulate(..., irreversible=True) to track broken bonds"
        )
    return solution.history
