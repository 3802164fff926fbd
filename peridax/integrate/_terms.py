r"""Force terms for :func:`peridax.integrate._stepper.solve`: what ``F`` is, and the loads and state it carries.

A term gives the stepper ``evaluate(u, g, history) -> (F, R)`` (the force per unit area and,
with a moving collar, the collar reaction ``R = dPD_h/dg``), ``update_history``, the loads
``load(t)`` (body force ``b``, N/m^3) and ``collar(t)`` (collar displacement ``g``, m), the
energies ``potential`` and ``dissipated`` (J), ``density`` (kg/m^3), ``cell_area`` (m^2),
``in_body`` (the mask of ``D`` or ``None``) and the field reductions ``total`` (sum) and
``peak`` (max), which a term split across devices makes global.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ..model import Model, dissipated, irreversible_energy, irreversible_force, update_history
from ._adjoints import AbstractAdjoint


class FieldTerm(eqx.Module):
    """The common part of every term: no loads, no collar, no history; sums and maxima over the local field."""

    @property
    def moving_load(self) -> bool:
        return False

    def load(self, t: Array) -> Array | None:
        return None

    def collar(self, t: Array) -> Array | None:
        return None

    def update_history(self, u: Array, g: Array | None, history: Array) -> Array:
        raise ValueError(f"{type(self).__name__} carries no bond history")

    def dissipated(self, history: Array) -> Array:
        raise ValueError(f"{type(self).__name__} carries no bond history")

    def total(self, x: Array) -> Array:
        return jnp.sum(x)

    def peak(self, x: Array) -> Array:
        return jnp.max(x)


class ModelTerm(FieldTerm):
    """A :class:`Model`'s force with its body force ``b`` (array or ``b(t, x)``), collar ``g(t, x)``, bond history."""

    model: Model
    body: Any  # None, an array (nx, ny), or a callable b(t, x)
    collar_fn: Callable[[Array, Array], Array] | None  # a function, or an eqx.Module (its arrays traced)
    adjoint: AbstractAdjoint = eqx.field(static=True)  # what the steps' force is (peridax.integrate._adjoints)
    dtype: Any = eqx.field(static=True)

    @property
    def moving_load(self) -> bool:
        return callable(self.body)

    @property
    def cell_area(self) -> float:
        return self.model.grid.cell_area

    @property
    def in_body(self) -> Array | None:
        return None if not self.model.grid.is_masked else jnp.asarray(self.model.grid.mask)

    def density(self, dtype) -> Array:
        return self.model.material.density.astype(dtype)

    def load(self, t: Array) -> Array | None:
        if self.body is None:
            return None
        if callable(self.body):
            return jnp.asarray(self.body(t, self.model.grid.coordinates().astype(self.dtype)), self.dtype)
        return self.body

    def collar(self, t: Array) -> Array | None:
        if self.collar_fn is None:
            return None
        return jnp.asarray(self.collar_fn(t, self.model.collar_coordinates().astype(self.dtype)), self.dtype)

    def evaluate(self, u: Array, g: Array | None, history: Array | None) -> tuple[Array, Array | None]:
        model, h2 = self.model, self.model.grid.cell_area
        if history is not None:
            if self.collar_fn is None:
                return irreversible_force(model, u, None, history), None
            du, dg = jax.grad(irreversible_energy, argnums=(1, 2))(model, u, g, history)
            return -du / h2, dg
        if self.collar_fn is None:
            return self.adjoint.force(model)(u), None
        du, dg = jax.grad(model.energy, argnums=(0, 1))(u, g)
        return -du / h2, dg

    def update_history(self, u: Array, g: Array | None, history: Array) -> Array:
        return update_history(self.model, u, g, history)

    def potential(self, u: Array, g: Array | None, history: Array | None) -> Array:
        if history is None:
            return self.model.energy(u, g)
        return irreversible_energy(self.model, u, g, history)

    def dissipated(self, history: Array) -> Array:
        return dissipated(self.model, history)
