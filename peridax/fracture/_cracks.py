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

from .. import _checks
from ..model import Grid, vertex_problem
from ..model import polyline as _polyline


def subtended_angle(x: Float[ArrayLike, "... 2"], points: ArrayLike) -> Float[Array, "..."]:  # noqa: UP037 (a jaxtyping shape string, not a quoted annotation)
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
    problem = vertex_problem(p, grid.extent)
    if problem is not None:
        raise ValueError(f"points must {problem}; got {p.tolist()}")
    return jnp.asarray(jump) * subtended_angle(grid.coordinates(), p) / (2.0 * np.pi)


def opened_crack_energy(model, angle: float | Array, jump: float | Array) -> Float[Array, ""]:
    r"""Discrete strain energy per unit length (J/m) of a straight crack along ``angle`` opened by ``jump``.

    A step ``u = jump * H(n . x - c)`` with normal ``n = (-sin angle, cos angle)`` is cut by
    ``|o . n| / h`` bonds of offset ``o`` per unit crack length (averaged over the line's
    position ``c``; exact on a periodic grid for every rational direction), each holding
    ``h^2 w_o f(jump^2 / (|o| h))`` from each end, so

        E / length = sum_o w_o |o . n| h f(jump^2 / (|o| h)).

    With ``jump -> inf`` at ``angle = 0`` this is ``model.energy_release_rate`` (the discrete
    ``G_c,h``); at other angles it shows the stencil's anisotropy. Bulk value: bonds leaving a
    free boundary or reaching a collar are not modelled. ``angle`` in rad, ``jump`` in m.
    """
    oh = jnp.asarray(model.offsets * model.grid.spacing)
    angle = jnp.asarray(angle, oh.dtype)
    normal = jnp.stack([-jnp.sin(angle), jnp.cos(angle)])
    r = jnp.asarray(model.bond_length)
    s = jnp.asarray(jump) ** 2 / r
    return jnp.sum(model.weights * jnp.abs(oh @ normal) * model.material.potential(s))


def periodic_step(grid: Grid, direction: tuple[int, int], jump: float | Array) -> tuple[Float[Array, "nx ny"], float]:
    r"""Two fully opened straight cracks on a periodic grid, and their total length (m).

    ``direction = (p, q)`` (coprime integers, not both zero) is the cracks' direction in
    units of ``h``; with the integer normal ``N = (-q, p)``, node ``i`` gets ``u_i = jump``
    where ``(N . i) mod n < n / 2`` and 0 elsewhere (``n = nx = ny``), a band bounded by two
    cracks of total length ``2 n |N| h``. Every bond crossing them sees exactly ``jump``,
    so ``model.energy(u) = length * opened_crack_energy(model, atan2(q, p), jump)`` to round-off.
    """
    nx, ny = grid.shape
    if grid.boundary != "periodic" or nx != ny:
        raise ValueError(f"grid must be periodic and square for a periodic step; got {grid.boundary!r}, shape {grid.shape}")
    p, q = (int(c) for c in direction)
    if (p, q) == (0, 0) or np.gcd(p, q) != 1:
        raise ValueError(f"direction must be two coprime integers (p, q), not both zero; got {direction!r}")
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    band = np.mod(-q * i + p * j, nx) < nx // 2
    return jnp.asarray(jump) * jnp.asarray(band, dtype=jnp.result_type(float)), 2.0 * nx * float(np.hypot(p, q)) * grid.spacing
