r"""The per-save diagnostics a run can save: the one registry the scene schema, the CLI and the figures read.

Each entry is ``f(model, u, collar=None)`` at one save, jitted once per model:

* fields ``(nx, ny)`` (:data:`SAVED_FIELDS`, a scene's ``outputs.fields``, a results file's
  ``/fields``): ``damage``, the weighted fraction ``P(x)`` of critically stretched bonds
  (:func:`peridax.damage`, docs/physics.md §3), dimensionless in ``[0, 1]``;
* scalars (:data:`SAVED_SERIES`, ``outputs.diagnostics``, ``/diagnostics``): ``crack_length``,
  the Cauchy-Crofton count of broken bonds over the stencil's directions
  (:func:`peridax.crack_length`, m), and ``max_damage = max_x P(x)``.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
from jaxtyping import Array

from .. import _compile
from ..model import Model
from ._diagnostics import crack_length, damage


@_compile.jit
def damage_field(model: Model, u: Array, collar: Array | None = None) -> Array:
    """:func:`peridax.damage` at one save (jitted once per model)."""
    return damage(model, u, collar=collar)


@_compile.jit
def crack_length_of(model: Model, u: Array, collar: Array | None = None) -> Array:
    """:func:`peridax.crack_length` at one save, in m (jitted once per model)."""
    return crack_length(model, u, collar=collar)


def max_damage(model: Model, u: Array, collar: Array | None = None) -> Array:
    """``max_x P(x)`` at one save: the largest :func:`damage_field` value."""
    return jnp.max(damage_field(model, u, collar))


Diagnostic = Callable[..., Array]  # f(model, u, collar=None)

SAVED_FIELDS: dict[str, Diagnostic] = {"damage": damage_field}
SAVED_SERIES: dict[str, Diagnostic] = {"crack_length": crack_length_of, "max_damage": max_damage}
SAVED: dict[str, Diagnostic] = SAVED_FIELDS | SAVED_SERIES  # every name a run can save
