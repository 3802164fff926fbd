r"""Synthetic running cracks: opened faces along a path, the mode III LEFM field at its tip (docs/physics.md §6).

The path ends at ``tip`` with tangent angle ``angle`` (rad); it is straight
(``radius=None``) or a circular arc of signed ``radius`` (m; > 0 curves to the left of the
direction of travel), continued behind the tip out of the body. With path coordinates
``s`` (signed arc length from the tip, < 0 behind it) and ``n`` (distance to the left of the
path), ``r = hypot(s, n)``, ``theta = atan2(n, s)``, the field is
``u = K sqrt(2 r / pi) / G sin(theta / 2)``: the faces open by ``2 K sqrt(2 r / pi) / G``
behind the tip, and the tip carries the mode III singular field (polar coordinates for a
straight path, rotated with the path).
"""

from __future__ import annotations

import math

import numpy as np


def _path_coordinates(x: np.ndarray, tip, angle: float, radius: float | None):
    t = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-t[1], t[0]])
    d = x - np.asarray(tip, dtype=float)
    if radius is None:
        return d @ t, d @ normal
    centre = np.asarray(tip, dtype=float) + radius * normal
    a = x - centre
    b = -radius * normal  # tip - centre
    phi = np.arctan2(b[0] * a[..., 1] - b[1] * a[..., 0], a @ b)  # signed angle from the tip, about the centre
    return radius * phi, math.copysign(1.0, radius) * (abs(radius) - np.linalg.norm(a, axis=-1))


def mode_iii_crack_field(
    x, *, tip, angle: float = 0.0, radius: float | None = None, stress_intensity: float, shear_modulus: float
):
    """``u = K sqrt(2 r / pi) / G sin(theta / 2)`` (m) at points ``x`` ``(..., 2)`` (m) in path coordinates (module doc).

    Args:
        tip: crack tip ``(2,)`` (m). angle: tangent direction at the tip (rad).
        radius: signed arc radius (m), ``None`` for a straight path.
        stress_intensity: ``K_III`` (Pa m^1/2). shear_modulus: ``G`` (Pa).
    """
    x = np.asarray(x, dtype=float)
    s, n = _path_coordinates(x, tip, angle, radius)
    r, theta = np.hypot(s, n), np.arctan2(n, s)
    return stress_intensity * np.sqrt(2.0 * r / math.pi) / shear_modulus * np.sin(0.5 * theta)


def crack_path_length(box, *, tip, angle: float = 0.0, radius: float | None = None, samples: int = 200_001) -> float:
    """Length (m) of the path from ``tip`` back to where it leaves the box ``[0, W] x [0, H]``."""
    W, H = box
    smax = 2.0 * (W + H)
    s = np.linspace(0.0, -smax, samples)
    t = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-t[1], t[0]])
    if radius is None:
        p = np.asarray(tip) + s[:, None] * t
    else:
        phi = s / radius
        centre = np.asarray(tip) + radius * normal
        rot = np.stack([np.cos(phi), -np.sin(phi), np.sin(phi), np.cos(phi)], axis=-1).reshape(-1, 2, 2)
        p = centre + rot @ (-radius * normal)
    inside = (p[:, 0] >= 0) & (p[:, 0] <= W) & (p[:, 1] >= 0) & (p[:, 1] <= H)
    first_out = int(np.argmin(inside)) if not inside.all() else samples - 1
    return float(-s[first_out])
