r"""What a scene builds on the grid: the body mask, the material, initial displacement, collar and body force.

* body ``D``: the ``mask.file`` array (all nodes without one) minus the voids
  (``mask.rectangles``, ``disks``, ``polygons``; a node is void when its centre is inside);
* material from ``[material]``, or by :func:`peridax.calibrate` from ``[calibration]``: the
  discrete model on the scene's spacing and quadrature (``model = "discrete"``, the default:
  the run's ``G_h``, ``G_c,h``, ``c_s,h`` are the targets), or the continuum closed form
  (``model = "continuum"``, ``docs/physics.md`` §2);
* ``u0 = sum_cracks crack_opening(grid, points, jump) + A sin sin + U_0 s(x) + noise``;
* a dirichlet collar ``g(t, x) = u_init(x) + U(t) s(x)``: the initial field continued
  into the collar plus the ramp ``U(t) = U_0 + (U_max - U_0) min(t / ramp, 1)`` times
  ``s = clip(2 y / L_y - 1, -1, 1)`` (faces ``"y"``; ``x`` for faces ``"x"``). Where a
  notch crosses a side face (``x = 0`` or ``x = L_x``) at height ``y_c``, the collar
  beyond that face is split along the notch, ``s = sign(y - y_c)``: the notch's mouth is
  open. Voids inside the box of a dirichlet grid are collar nodes held at ``g = 0``
  (rigid inclusions);
* a Gaussian body force ``b = A min(t / ramp, 1) exp(-|x - c|^2 / r^2)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..calibration import calibrate
from ..fracture import crack_opening, subtended_angle
from ..model import INFLUENCES, POTENTIALS, AbstractInfluence, AbstractPotential, Grid, Material, Polynomial


def grid(s: dict) -> Grid:
    """The scene's :class:`Grid`: shape, spacing ``L_x / n_x``, boundary and body mask."""
    (nx, ny), (lx, _) = s["grid"]["shape"], s["grid"]["size"]
    box = Grid(shape=(nx, ny), spacing=lx / nx, boundary=s["grid"]["boundary"])
    body = _body(s.get("mask", {}), np.asarray(box.coordinates(), np.float64))
    return box if body is None else Grid(shape=(nx, ny), spacing=lx / nx, boundary=box.boundary, mask=body)


def _body(mask: dict, x: np.ndarray) -> np.ndarray | None:
    """Boolean ``(nx, ny)`` body ``D`` from ``[mask]`` at node centres ``x``, or ``None`` without a mask."""
    if not mask or not (mask.get("file") or mask["rectangles"] or mask["disks"] or mask["polygons"]):
        return None
    body = np.load(mask["file"], allow_pickle=False) if mask.get("file") else np.ones(x.shape[:-1], bool)
    X, Y = x[..., 0], x[..., 1]
    for x0, y0, x1, y1 in mask["rectangles"]:
        body &= ~((X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1))
    for cx, cy, r in mask["disks"]:
        body &= np.hypot(X - cx, Y - cy) > r
    for polygon in mask["polygons"]:
        body &= ~_inside(np.asarray(polygon, np.float64), X, Y)
    return body


def _inside(p: np.ndarray, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Even-odd rule: points ``(X, Y)`` inside the closed polygon ``p`` ``(n, 2)``."""
    inside = np.zeros(X.shape, bool)
    for (ax, ay), (bx, by) in zip(p, np.roll(p, -1, axis=0)):
        straddle = (ay > Y) != (by > Y)
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = ax + (Y - ay) * (bx - ax) / (by - ay)
        inside ^= straddle & (X < cross)
    return inside


def material(s: dict) -> Material:
    """The scene's :class:`Material`: from ``[material]``, or by :func:`peridax.calibrate` from ``[calibration]`` (module doc)."""
    if "material" in s:
        m = s["material"]
        family: Callable[..., AbstractPotential] = POTENTIALS[m["potential"]]  # a concrete family of the registry
        return Material(
            potential=family(fp0=m["fp0"], finf=m["finf"]),
            influence=influence(m["influence"]),
            horizon=m["horizon"],
            density=m["density"],
        )
    c = s["calibration"]
    fit = calibrate(
        shear_modulus=c["shear_modulus"],
        wave_speed=c.get("wave_speed"),
        density=c.get("density"),
        energy_release_rate=c["energy_release_rate"],
        horizon=c["horizon"],
        potential=c["potential"],
        influence=influence(c["influence"]),
        grid=calibration_grid(s) if c["model"] == "discrete" else None,
        quadrature=s["quadrature"],
    )
    if not fit.converged:
        raise ValueError(fit.message)
    return fit.material


def calibration_grid(s: dict) -> Grid:
    """The grid a ``"discrete"`` calibration fits on: the scene's spacing ``h``, periodic, ``max(8, ceil(4 eps / h))`` nodes a side.

    ``G_h = f'(0) sum_o w_o |o| h`` and ``G_c,h = f_inf sum_o w_o |o_y| h`` are sums over the
    bulk stencil, which depends on ``m = eps / h`` and the quadrature alone (not on the
    boundary, the mask or the notch), so a periodic grid a few horizons wide gives the
    scene's model's constants.
    """
    (nx, _), (lx, _) = s["grid"]["shape"], s["grid"]["size"]
    h, eps = lx / nx, s["calibration"]["horizon"]
    n = max(8, math.ceil(4 * eps / h))
    return Grid(shape=(n, n), spacing=h, boundary="periodic")


def influence(spec) -> AbstractInfluence:
    """A name of :data:`peridax.model.INFLUENCES` (``"constant"``, ``"linear"``) or polynomial coefficients ``[c0, c1, ...]`` of ``J(q)``."""
    if isinstance(spec, str):
        return INFLUENCES[spec]()
    return Polynomial(jnp.asarray(spec, jnp.result_type(float)))


def initial_displacement(s: dict, grid: Grid, key: Array) -> Array:
    """``u0``: standing wave + pre-cracks + collar pre-load + seeded noise, on the body's nodes."""
    dtype = jnp.result_type(float)
    u0 = jnp.asarray(initial_field(s.get("initial", {}))(grid, grid.coordinates()), dtype)
    for crack in s.get("initial", {}).get("cracks", []):
        u0 = u0 + crack_opening(grid, crack["points"], crack["jump"]).astype(dtype)
    load = s.get("loading", {}).get("collar")
    if load is not None:
        u0 = u0 + load["start"] * _face_profile(load["faces"], grid.extent, grid.coordinates(), []).astype(dtype)
    noise = s.get("initial", {}).get("noise", 0.0)
    if noise > 0:
        u0 = u0 + jax.random.uniform(key, grid.shape, dtype, -noise, noise)
    return u0


def initial_field(initial: dict) -> Callable:
    """``u_init(grid, x)`` without the cracks and noise: the standing wave (zero without one)."""
    wave = initial.get("wave")

    def u_init(grid: Grid, x: Array) -> Array:
        if wave is None:
            return jnp.zeros(x.shape[:-1], x.dtype)
        (lx, ly), (k1, k2) = grid.extent, wave["modes"]
        return wave["amplitude"] * jnp.sin(2 * jnp.pi * k1 * x[..., 0] / lx) * jnp.sin(2 * jnp.pi * k2 * x[..., 1] / ly)

    return u_init


def _ramp(amplitude: Array | float, ramp: float, t: Array, start: Array | float = 0.0) -> Array | float:
    return start + (amplitude - start) * (jnp.minimum(t / ramp, 1.0) if ramp > 0 else 1.0)


def _face_profile(faces: str, extent: tuple[float, float], x: Array, splits: list) -> Array:
    """``s(x) = clip(2 y / L_y - 1, -1, 1)`` (``x`` for faces ``"x"``), ``sign(y - y_c)`` beyond a split side face."""
    axis = 1 if faces == "y" else 0
    profile = jnp.clip(2 * x[..., axis] / extent[axis] - 1, -1.0, 1.0)
    for side, at in splits:  # side: 0 (the face at 0) or 1 (the face at L)
        beyond = x[..., 1 - axis] < 0 if side == 0 else x[..., 1 - axis] > extent[1 - axis]
        profile = jnp.where(beyond, jnp.sign(x[..., axis] - at), profile)
    return profile


def notch_splits(notch: list, faces: str, extent: tuple[float, float]) -> list[tuple[int, float]]:
    """``(side, y_c)`` for the first crossing of each side face (``x = 0``: 0, ``x = L_x``: 1) by a notch, within the face."""
    axis = 1 if faces == "y" else 0
    across, length = extent[1 - axis], extent[axis]
    found: dict[int, float] = {}
    for line in notch:
        for a, b in zip(line[:-1], line[1:]):
            for side, wall in ((0, 0.0), (1, across)):
                if side in found or (a[1 - axis] - wall) * (b[1 - axis] - wall) > 0 or a[1 - axis] == b[1 - axis]:
                    continue
                at = a[axis] + (wall - a[1 - axis]) / (b[1 - axis] - a[1 - axis]) * (b[axis] - a[axis])
                if 0 < at < length:
                    found[side] = at
    return sorted(found.items())


class Frozen:
    """Plain scene data (dicts, lists, numbers) made hashable, so that equal data is one static ``jit`` argument."""

    def __init__(self, value):
        self.value = value
        self._key = _frozen(value)

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, Frozen) and self._key == other._key


def _frozen(value):
    if isinstance(value, dict):
        return tuple(sorted((k, _frozen(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return value


class Collar(eqx.Module):
    """``g(t, x)`` of a dirichlet scene (see the module doc): one compiled run serves every load value.

    ``amplitude`` and ``start`` (m) of ``[loading.collar]`` are arrays (pytree leaves: traced,
    so a new load needs no new compile, and ``jax.grad`` / ``jax.vmap`` over them work; see
    :meth:`with_load`); ``None`` without a load. Static: ``initial`` (the scene's ``[initial]``),
    ``ramp`` (s) and ``faces`` of the load, ``splits`` the notch's :func:`notch_splits`, ``grid``
    the scene's grid (its mask: the voids).
    """

    amplitude: Array | None
    start: Array | None
    initial: Frozen = eqx.field(static=True)
    ramp: float = eqx.field(static=True)
    faces: str = eqx.field(static=True)
    splits: tuple = eqx.field(static=True)
    grid: Grid = eqx.field(static=True)

    def __call__(self, t: Array, x: Array) -> Array:
        initial, grid = self.initial.value, self.grid
        value = initial_field(initial)(grid, x)
        for crack in initial.get("cracks", []):
            value = value + crack["jump"] * subtended_angle(x, crack["points"]) / (2 * math.pi)
        if self.amplitude is not None and self.start is not None:
            amplitude, start = self.amplitude.astype(x.dtype), self.start.astype(x.dtype)
            profile = _face_profile(self.faces, grid.extent, x, list(self.splits))
            value = value + _ramp(amplitude, self.ramp, t, start) * profile
        return value if not grid.is_masked else jnp.where(_in_void(jnp.asarray(~grid.mask), grid.spacing, x), 0.0, value)

    def with_load(self, amplitude, start=None) -> Collar:
        """This collar with ``amplitude`` (and ``start``, default: kept), m: scalars or traced arrays.

        ``U(t) = start + (amplitude - start) min(t / ramp, 1)``. The initial field of the scene
        holds its own ``start`` (the pre-load of ``u0``): change ``start`` together with ``u0``.
        """
        if self.amplitude is None:
            raise ValueError("with_load: this collar has no [loading.collar]; add one to the scene to load it")
        start = self.start if start is None else jnp.asarray(start)
        return eqx.tree_at(lambda c: (c.amplitude, c.start), self, (jnp.asarray(amplitude), start))


def collar(s: dict, grid: Grid) -> Collar | None:
    """``g(t, x)``: the initial field (cracks included) continued into the collar, the face ramp, 0 in voids."""
    initial, load = s.get("initial", {}), s.get("loading", {}).get("collar")
    if not initial.get("cracks", []) and "wave" not in initial and load is None:
        return None
    if load is None:
        return Collar(None, None, Frozen(initial), 0.0, "y", (), grid)
    splits = tuple(notch_splits(s["notch"], load["faces"], grid.extent))
    amplitude, start = (jnp.asarray(float(load[k])) for k in ("amplitude", "start"))
    return Collar(amplitude, start, Frozen(initial), float(load["ramp"]), load["faces"], splits, grid)


def _in_void(void: Array, h: float, x: Array) -> Array:
    """Whether ``x`` lies in a node cell of the box that the mask removed."""
    i, j = jnp.floor(x[..., 0] / h).astype(jnp.int32), jnp.floor(x[..., 1] / h).astype(jnp.int32)
    nx, ny = void.shape
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    return inside & void[jnp.clip(i, 0, nx - 1), jnp.clip(j, 0, ny - 1)]


class BodyForce(eqx.Module):
    """``b(t, x) = A min(t / ramp, 1) exp(-|x - c|^2 / r^2)`` of ``spec`` (``[loading.body_force]``), static as :class:`Collar`."""

    spec: Frozen = eqx.field(static=True)

    def __call__(self, t: Array, x: Array) -> Array:
        spec = self.spec.value
        centre = tuple(spec["center"])
        r2 = (x[..., 0] - centre[0]) ** 2 + (x[..., 1] - centre[1]) ** 2
        return _ramp(spec["amplitude"], spec["ramp"], t) * jnp.exp(-r2 / spec["radius"] ** 2)


def body_force(spec: dict | None) -> BodyForce | None:
    """The :class:`BodyForce` of ``[loading.body_force]``, or ``None``."""
    return None if spec is None else BodyForce(Frozen(spec))
