r"""Segments in the grid: the one rule for whether a bond crosses a polyline (a notch, a crack cut).

Host numpy, once, when a model is built: :func:`cut_bonds` gives the ``(K, nx, ny)`` bonds a
polyline cuts, from :func:`crosses`, which the bond layer (:mod:`peridax.model._bonds`) applies to
the notch of a :class:`peridax.Model` and to the crack cuts of :class:`peridax.limit.LocalModel`.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import ArrayLike

from ._grid import Grid


def polyline(points: ArrayLike, name: str = "points") -> np.ndarray:
    """``points`` as a checked ``(n >= 2, 2)`` float64 array of distinct, finite vertices (m); errors name ``name``."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError(f"{name} must be an array of shape (n >= 2, 2) of crack vertices, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite")
    lengths = np.hypot(*np.diff(p, axis=0).T)
    if np.any(lengths <= 0):
        raise ValueError(f"{name} must not repeat: segment {int(np.argmin(lengths))} has zero length")
    return p


def _side(d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Sign of the cross product ``d x w``, with ``|d x w| < 1e-9`` (collinear up to round-off) as 0."""
    c = d[..., 0] * w[..., 1] - d[..., 1] * w[..., 0]
    return np.where(np.abs(c) < 1e-9, 0.0, np.sign(c))


def crosses(x: np.ndarray, o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    r"""The one segment-crossing rule: whether the bonds ``x -> x + o`` cross the segment ``a -> b``.

    Node-index units (``x`` ``(..., 2)``, offset ``o`` ``(2,)``, points ``a``, ``b`` ``(2,)``). The
    bond and the segment straddle each other (``x``, ``x + o`` on opposite sides of ``ab``, and
    ``a``, ``b`` on opposite sides of the bond's line), with collinear-to-round-off (``1e-9``)
    counted as "on the line" and a point on a line counted on its negative side; the bond's
    line is oriented the same way for ``o`` and ``-o``, so bond ``(x, o)`` crosses exactly
    when its reverse ``(x + o, -o)`` does.
    """
    sign = 1.0 if (o[0] > 0 or (o[0] == 0 and o[1] > 0)) else -1.0
    straddle_ab = (_side(b - a, x - a) > 0) != (_side(b - a, x + o - a) > 0)
    straddle_pq = (sign * _side(o, a - x) > 0) != (sign * _side(o, b - x) > 0)
    return straddle_ab & straddle_pq


def cut_bonds(grid: Grid, offsets: np.ndarray, points: ArrayLike, name: str = "notch") -> np.ndarray:
    r"""Boolean ``(K, nx, ny)``: which bonds ``(x_i, x_i + o h)`` cross the polyline ``points`` (m) (host numpy).

    A bond is cut when it :func:`crosses` a segment of the polyline, so the force stays the
    gradient of the energy (a bond and its reverse are cut together). On a periodic grid the
    notch's periodic images cut too. At least one point of the polyline must lie in the grid's
    box (``name`` is the argument named when not).
    """
    p = polyline(points, name)
    lx, ly = grid.extent
    t = np.linspace(0.0, 1.0, 1025)[:, None, None]
    samples = (p[:-1] + t * (p[1:] - p[:-1])).reshape(-1, 2)
    inside = (samples[:, 0] > 0) & (samples[:, 0] < lx) & (samples[:, 1] > 0) & (samples[:, 1] < ly)
    if not inside.any():
        raise ValueError(f"{name} must cross the body [0, {lx:g}] x [0, {ly:g}]; got points {p.tolist()} (outside)")
    nx, ny = grid.shape
    x = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), axis=-1).astype(np.float64)
    p = p / grid.spacing - 0.5  # node (i, j) sits at index coordinates (i, j)
    shifts = [(0.0, 0.0)]
    if grid.boundary == "periodic":
        shifts = [(a * nx, b * ny) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    cut = np.zeros((len(offsets),) + grid.shape, dtype=bool)
    for k, o in enumerate(np.asarray(offsets, dtype=np.float64)):
        for shift in shifts:
            for a, b in zip(p[:-1] + shift, p[1:] + shift):
                cut[k] |= crosses(x, o, a, b)
    return cut
