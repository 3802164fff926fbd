r"""Offsets in the horizon and their quadrature areas (docs/physics.md §5), host numpy, once.

With ``m = eps / h``, an integer offset ``o != 0`` belongs to the stencil when
its cell ``[o - 1/2, o + 1/2]^2`` (in units of ``h``) meets the disk of radius
``m``. The quadrature of the horizon integral is
``int g(y) dy ~ sum_o A_o g(x + o h)`` with

* ``"partial_area"`` (default): ``A_o`` the exact area of cell ``∩`` disk, from
  the closed form of the circular segment;
* ``"full"``: ``A_o = h^2`` for cells whose centre lies in the closed disk, 0
  otherwise (the classic "meshfree" rule);
* ``"partial_area_compatible"``, ``"full_compatible"``: the same areas, scaled
  by the model (which knows ``J``) by one factor ``G / G_h`` so that the
  discrete shear modulus equals the continuum one at every ``m`` (second
  moment matched; asymptotically compatible at fixed ``m``, docs/physics.md §5).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _checks

QUADRATURES = ("partial_area", "full", "partial_area_compatible", "full_compatible")
COMPATIBLE_SUFFIX = "_compatible"


class Stencil(NamedTuple):
    """Offsets ``(K, 2)`` (ints), areas ``(K,)`` in units of ``h^2``, bond lengths ``(K,)`` in units of ``h``."""

    offsets: np.ndarray
    area: np.ndarray
    length: np.ndarray

    @property
    def radius(self) -> int:
        """Largest ``|o_x|`` or ``|o_y|``: the width of the padding the stencil needs."""
        return int(np.abs(self.offsets).max())


def _antiderivative(x: np.ndarray, r: float) -> np.ndarray:
    """``int_0^x sqrt(r^2 - t^2) dt`` for ``|x| <= r``."""
    x = np.clip(x, -r, r)
    return 0.5 * (x * np.sqrt(np.maximum(r * r - x * x, 0.0)) + r * r * np.arcsin(x / r))


def _quadrant_area(a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """Area of ``{x >= a, y >= b}`` inside the disk of radius ``r``, for ``a, b >= 0``."""
    xb = np.sqrt(np.maximum(r * r - b * b, 0.0))
    area = _antiderivative(xb, r) - _antiderivative(a, r) - b * (xb - a)
    return np.where(a * a + b * b < r * r, np.maximum(area, 0.0), 0.0)


def _first_quadrant_pieces(o: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cell ``[o - 1/2, o + 1/2]`` folded into ``[0, inf)``: one or two intervals."""
    a = np.abs(o).astype(np.float64)
    lo, hi = np.maximum(a - 0.5, 0.0), a + 0.5
    centred = a == 0
    # a centred cell [-1/2, 1/2] folds into [0, 1/2] twice
    return [(lo, np.where(centred, 0.5, hi)), (np.where(centred, 0.0, lo), np.where(centred, 0.5, lo))]


def cell_disk_area(offsets: np.ndarray, m: float) -> np.ndarray:
    """Exact area (units of ``h^2``) of each offset's cell inside the disk of radius ``m``."""
    total = np.zeros(len(offsets))
    for x0, x1 in _first_quadrant_pieces(offsets[:, 0]):
        for y0, y1 in _first_quadrant_pieces(offsets[:, 1]):
            total += _quadrant_area(x0, y0, m) - _quadrant_area(x1, y0, m) - _quadrant_area(x0, y1, m) + _quadrant_area(x1, y1, m)
    return np.clip(total, 0.0, 1.0)


def build_stencil(ratio: float, quadrature: str = "partial_area", *, radius: int | None = None) -> Stencil:
    """The stencil of ``m = ratio = eps / h`` for a quadrature rule.

    ``radius`` (optional) extends the candidate offsets to ``|o_x|, |o_y| <= radius``
    so that models of different horizons share one set of offsets (their areas
    are zero past their own horizon).
    """
    _checks.positive("horizon / spacing", ratio)
    _checks.choice("quadrature", quadrature, QUADRATURES)
    reach = int(np.ceil(ratio + 0.5))
    if radius is not None:
        reach = max(reach, _checks.integer("stencil_radius", radius, minimum=1))
    ox, oy = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij")
    offsets = np.stack([ox.ravel(), oy.ravel()], axis=1)
    offsets = offsets[np.any(offsets != 0, axis=1)]
    length = np.hypot(offsets[:, 0], offsets[:, 1]).astype(np.float64)
    if quadrature.startswith("partial_area"):
        area = cell_disk_area(offsets, ratio)
    else:
        area = (length <= ratio * (1 + 1e-12)).astype(np.float64)
    keep = area > 0 if radius is None else np.ones(len(offsets), dtype=bool)
    return Stencil(offsets[keep], area[keep], length[keep])
