"""The uniform grid of nodes of the body ``D`` and its boundary kind (docs/physics.md §1, §5).

Node ``(i, j)`` sits at the centre of its cell, ``x = ((i + 1/2) h, (j + 1/2) h)``,
so the bounding box of the grid is ``[0, nx h] x [0, ny h]`` tiled by the
cells. Geometry is configuration, not data: a grid is static under ``jit``.
"""

from __future__ import annotations

import hashlib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _checks

BOUNDARIES = ("periodic", "dirichlet", "free")
MIN_NODES = 2  # nodes per axis: a horizon with h <= eps < n h needs n >= 2 (scene files check the same rule)


class FrozenArray:
    """A read-only numpy array that can be a static (hashable) pytree field."""

    __slots__ = ("array", "_key")

    def __init__(self, array: np.ndarray):
        a = np.array(array, copy=True)
        a.flags.writeable = False
        self.array = a
        self._key = (a.shape, a.dtype.str, hashlib.sha1(a.tobytes()).hexdigest())

    def __hash__(self):
        return hash(self._key)

    def __eq__(self, other):
        return isinstance(other, FrozenArray) and self._key == other._key

    def __repr__(self):
        return f"FrozenArray(shape={self.array.shape}, dtype={self.array.dtype})"


class Grid(eqx.Module):
    """Nodes of ``D`` on a uniform grid.

    Args:
        shape: ``(nx, ny)``, number of nodes along x and y (each >= ``MIN_NODES`` = 2).
        spacing: ``h`` in m, > 0.
        boundary: ``"periodic"`` (a torus), ``"dirichlet"`` (a collar of
            prescribed displacement, wider than the horizon, is added around
            ``D`` by the model) or ``"free"`` (bonds leaving ``D`` do not exist).
        mask: optional boolean ``(nx, ny)`` array marking the nodes of ``D``
            inside the box (a disk, a plate with a hole). Nodes outside the mask
            are void for ``"periodic"`` and ``"free"``, and part of the collar
            for ``"dirichlet"``.
    """

    shape: tuple[int, int] = eqx.field(static=True)
    spacing: float = eqx.field(static=True)
    boundary: str = eqx.field(static=True, default="periodic")
    _mask: FrozenArray | None = eqx.field(static=True, default=None)

    def __init__(self, shape, spacing, boundary="periodic", mask=None):
        if not isinstance(shape, (tuple, list)) or len(shape) != 2:
            raise ValueError(f"shape must be a pair (nx, ny) of integers >= {MIN_NODES}, got {shape!r}")
        self.shape = tuple(_checks.integer(f"shape[{i}]", n, minimum=MIN_NODES) for i, n in enumerate(shape))
        _checks.positive("spacing", spacing)
        _checks.scalar("spacing", spacing)
        self.spacing = float(spacing)
        self.boundary = _checks.choice("boundary", boundary, BOUNDARIES)
        if mask is None:
            self._mask = None
        else:
            m = np.asarray(mask)
            if m.dtype != np.bool_:
                raise TypeError(f"mask must be a boolean array, got dtype {m.dtype}")
            if m.shape != self.shape:
                raise ValueError(f"mask must have shape {self.shape} (the grid's shape), got {m.shape}")
            if not m.any():
                raise ValueError("mask must mark at least one node of D; it is all False")
            self._mask = None if m.all() else FrozenArray(m)

    @property
    def mask(self) -> np.ndarray:
        """Boolean ``(nx, ny)`` array of the nodes of ``D`` (all True without a mask)."""
        if self._mask is None:
            return np.ones(self.shape, dtype=bool)
        return self._mask.array

    @property
    def is_masked(self) -> bool:
        return self._mask is not None

    @property
    def extent(self) -> tuple[float, float]:
        """Side lengths ``(nx h, ny h)`` of the bounding box, in m."""
        return (self.shape[0] * self.spacing, self.shape[1] * self.spacing)

    @property
    def cell_area(self) -> float:
        return self.spacing**2

    def coordinates(self, pad: int = 0) -> Float[Array, "nx ny 2"]:
        """Node positions ``((i + 1/2) h, (j + 1/2) h)``, shape ``(nx + 2 pad, ny + 2 pad, 2)``.

        ``pad > 0`` extends the grid by ``pad`` nodes on every side (the collar's nodes).
        """
        pad = _checks.integer("pad", pad, minimum=0)
        axes = [(np.arange(-pad, n + pad) + 0.5) * self.spacing for n in self.shape]
        x, y = np.meshgrid(*axes, indexing="ij")
        return jnp.asarray(np.stack([x, y], axis=-1))
