r"""Initial data with a jump across a segment or polyline: the paper's SBV pre-cracks.

For a segment ``A -> B`` the signed angle ``omega(x)`` that the segment subtends
from ``x`` (the angle from ``A - x`` to ``B - x``, in ``(-pi, pi]``) is smooth
everywhere except across the segment, where it jumps by ``2 pi``. So

    u(x) = jump * omega(x) / (2 pi)

has a jump of exactly ``jump`` across the segment (``u^+ - u^-`` with ``+`` on
the left of ``A -> B``), is smooth elsewhere and decays like ``1/|x|``. The
angles of the segments of a polyline add up and cancel at interior vertices.
A crack from an edge is a polyline whose first point lies outside the body.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _checks
from ._grid import Grid


def _polyline(points: ArrayLike) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError(f"points must be an array of shape (n >= 2, 2) of crack vertices, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    lengths = np.hypot(*np.diff(p, axis=0).T)
    if np.any(lengths <= 0):
        raise ValueError(f"points must not repeat: segment {int(np.argmin(lengths))} has zero length")
    return p


def subtended_angle(x: Float[ArrayLike, "... 2"], points: ArrayLike) -> Float[Array, "..."]:
    """Sum over the polyline's segments of the signed angle each subtends from ``x`` (rad)."""
    p = _polyline(points)
    x = jnp.asarray(x)
    total = jnp.zeros(x.shape[:-1], x.dtype)
    for a, b in zip(p[:-1], p[1:]):
        da, db = jnp.asarray(a, x.dtype) - x, jnp.asarray(b, x.dtype) - x
        cross = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
        dot = da[..., 0] * db[..., 0] + da[..., 1] * db[..., 1]
        total = total + jnp.arctan2(cross, dot)
    return total


def crack_opening(grid: Grid, points: ArrayLike, jump: float | Array) -> Float[Array, "nx ny"]:
    """Displacement with a jump ``jump`` (m) across the polyline ``points`` ``(n, 2)`` (m), smooth elsewhere.

    At least one vertex must lie inside the grid's bounding box.
    """
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a peridax.Grid, got {type(grid).__name__}")
    _checks.finite("jump", jump)
    p = _polyline(points)
    lx, ly = grid.extent
    inside = (p[:, 0] >= 0) & (p[:, 0] <= lx) & (p[:, 1] >= 0) & (p[:, 1] <= ly)
    if not inside.any():
        raise ValueError(f"points must put part of the crack inside the body [0, {lx:g}] x [0, {ly:g}]")
    return jnp.asarray(jump) * subtended_angle(grid.coordinates(), p) / (2.0 * np.pi)
