r"""Segments in the grid: the one polyline parser, and the one rule for whether a bond crosses a polyline.

Host numpy, once, when a model is built: :func:`cut_bonds` gives the ``(K, nx, ny)`` bonds a
polyline cuts, from :func:`crosses`, which the bond layer (:mod:`peridax.model._bonds`) applies to
the notch of a :class:`peridax.Model` and to the crack cuts of :class:`peridax.limit.LocalModel`.

A polyline (a notch, a crack cut, a pre-crack) is checked by :func:`polyline_problem` and
:func:`body_problem`, which the scene schema reads too: a scene and the Python API refuse the
same polylines with the same words.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jaxtyping import ArrayLike

from ._grid import Grid

Points = ArrayLike | Sequence[Sequence[float]]  # vertices [x, y] (m): an (n, 2) array or nested lists


def polyline_problem(points) -> str | None:
    """What ``points`` must be to be a polyline (the words after "must be"), or ``None`` when it is one.

    A polyline is ``n >= 2`` vertices ``[x, y]`` (m): real numbers, finite, no two consecutive equal
    (a segment of zero length has no direction to cut along).
    """
    try:
        p = np.asarray(points)
    except ValueError:  # ragged nesting
        p = np.empty((0,))
    if p.dtype.kind not in "iuf" or p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        return "an array of n >= 2 vertices [x, y] (m)"
    if not np.all(np.isfinite(p)):
        return "finite vertices [x, y] (m)"
    lengths = np.hypot(*np.diff(p.astype(np.float64), axis=0).T)
    if np.any(lengths <= 0):
        return f"vertices with no two consecutive equal (segment {int(np.argmin(lengths))} has zero length)"
    return None


def polyline(points: Points, name: str = "points") -> np.ndarray:
    """``points`` as a checked ``(n >= 2, 2)`` float64 array of distinct, finite vertices (m); ``name`` is the argument refused."""
    problem = polyline_problem(points)
    if problem is not None:
        raise ValueError(f"{name} must be {problem}; got {_show(points)}")
    return np.asarray(points, dtype=np.float64)


def polylines(lines, name: str) -> list[np.ndarray]:
    """One polyline ``(n, 2)`` as ``[lines]``, or a sequence of polylines (of any lengths); each checked by :func:`polyline`.

    ``name`` is the argument refused (``name[i]`` among several); what is no sequence at all is a ``TypeError``.
    """
    if isinstance(lines, (str, bytes)) or not hasattr(lines, "__len__"):
        raise TypeError(f"{name} must be a polyline, {polyline_problem(None)}, or a list of polylines; got {_show(lines)}")
    if len(lines) and _ndim(lines[0]) == 2:
        return [polyline(line, f"{name}[{i}]") for i, line in enumerate(lines)]
    return [polyline(lines, name)]


def _ndim(x) -> int:
    """``np.ndim(x)``, ``-1`` for a ragged nesting (which no polyline is)."""
    try:
        return np.ndim(x)
    except ValueError:
        return -1


def crosses_body(points: Points, extent: tuple[float, float]) -> bool:
    r"""Whether the polyline ``points`` has a point strictly inside the box ``(0, L_x) x (0, L_y)`` (exact).

    Segment ``a + t (b - a)``, ``t in [0, 1]``: on each axis the open slab ``0 < a_i + t d_i < L_i``
    is an open interval of ``t`` (all ``t`` or none when ``d_i = 0``); the segment enters the box
    when the two intervals and ``[0, 1]`` share a point (Liang-Barsky clipping).
    """
    p = np.asarray(points, dtype=np.float64)
    for a, b in zip(p[:-1], p[1:]):
        low, high = 0.0, 1.0
        for ai, di, side in zip(a, b - a, extent):
            if di == 0:
                low, high = (low, high) if 0 < ai < side else (1.0, 0.0)
            else:
                t0, t1 = sorted((-ai / di, (side - ai) / di))
                low, high = max(low, t0), min(high, t1)
        if low < high:  # an open interval of t meets [0, 1] in more than a point, or not at all
            return True
    return False


def body_problem(points: Points, extent: tuple[float, float]) -> str | None:
    """What a notch or crack cut must do (the words after "must"), or ``None`` when it :func:`crosses_body`."""
    lx, ly = extent
    return None if crosses_body(points, extent) else f"cross the body [0, {lx:g}] x [0, {ly:g}]"


def vertex_problem(points: Points, extent: tuple[float, float]) -> str | None:
    """What a pre-crack must do (the words after "must"), or ``None`` when a vertex lies in the closed box ``[0, L_x] x [0, L_y]``."""
    p, (lx, ly) = np.asarray(points, dtype=np.float64), extent
    inside = (p[:, 0] >= 0) & (p[:, 0] <= lx) & (p[:, 1] >= 0) & (p[:, 1] <= ly)
    return None if inside.any() else f"put at least one vertex inside the body [0, {lx:g}] x [0, {ly:g}]"


def _show(v) -> str:
    text = repr(v.tolist() if isinstance(v, np.ndarray) else v)
    return text if len(text) < 80 else text[:77] + "..."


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


def cut_bonds(grid: Grid, offsets: np.ndarray, points: Points, name: str = "notch") -> np.ndarray:
    r"""Boolean ``(K, nx, ny)``: which bonds ``(x_i, x_i + o h)`` cross the polyline ``points`` (m) (host numpy).

    A bond is cut when it :func:`crosses` a segment of the polyline, so the force stays the
    gradient of the energy (a bond and its reverse are cut together). On a periodic grid the
    notch's periodic images cut too. At least one point of the polyline must lie in the grid's
    box, :func:`crosses_body` (``name`` is the argument named when not).
    """
    p = polyline(points, name)
    problem = body_problem(p, grid.extent)
    if problem is not None:
        raise ValueError(f"{name} must {problem}; got {_show(p)}")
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
