r"""The small-horizon limit: the local wave equation, exact modes and measured convergence (docs/physics.md §4, §5).

The limit of the peridynamic motions as ``eps -> 0`` solves ``rho u_tt = G Laplace(u) + b``
away from the crack set. :class:`LocalModel` discretizes it with the
five-point Laplacian on the same grid (traction-free crack faces: the links that
cross a crack are cut) and runs under the same velocity-Verlet loop as the sweeps.

On a periodic grid a standing mode ``phi = sin(k . x)``-type is an exact eigenmode
of every linear operator here, so its frequency separates the errors:
``c_s |k|`` (local limit), ``material.dispersion`` (continuum peridynamics: the
nonlocal error), ``model.angular_frequency`` (the discrete operator: the spatial error)
and :func:`verlet_frequency` (the time stepper: ``sin(W dt / 2) = w dt / 2``, exact
for the discrete-in-time run).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _checks, _compile
from ..integrate import AutodiffAdjoint, FieldTerm, Limits, Solution, check_save, report, solve
from ..model import Bonds, Grid, Material, Model, polylines

_DIRECTIONS = ((1, 0), (-1, 0), (0, 1), (0, -1))


class LocalModel(eqx.Module):
    r"""The local limit ``rho u_tt = G Laplace(u)`` by second-order finite differences.

    ``F_i = (G / h^2) sum_{j ~ i} (u_j - u_i)`` over the four neighbours ``j`` linked
    to ``i``; ``E_h = (G / 2) sum_links (u_j - u_i)^2`` so ``F = -grad E_h / h^2``.
    Periodic grids wrap, a Dirichlet grid links to a zero collar, a free
    boundary, a mask's void and a crack cut links (zero normal derivative); the links are
    the bond layer's (:class:`peridax.model._bonds.Bonds`) over the four unit offsets, so a crack
    cuts them by the same rule as ``Model(..., notch=)`` cuts bonds.

    Args:
        material: gives ``G = material.shear_modulus`` (Pa) and ``rho = material.density``.
        grid: the :class:`Grid`.
        crack: optional polyline ``(n, 2)`` (m), or a list of them: links crossing it are cut.
    """

    shear_modulus: Float[Array, ""]
    density: Float[Array, ""]
    grid: Grid = eqx.field(static=True)
    bonds: Bonds  # the links to the four neighbours; the crack's cuts are its (4, nx, ny) array leaf

    def __init__(self, material: Material, grid: Grid, *, crack: ArrayLike | Sequence[ArrayLike] | None = None):
        if not isinstance(material, Material):
            raise TypeError(f"material must be a peridax.Material, got {type(material).__name__}")
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be a peridax.Grid, got {type(grid).__name__}")
        self.shear_modulus, self.density, self.grid = material.shear_modulus, material.density, grid
        self.bonds = Bonds(grid, np.asarray(_DIRECTIONS), [] if crack is None else polylines(crack, "crack"), name="crack")

    def _sum(self, u: Array, link, *, energy: bool) -> Array:
        """``sum_d link(u_j - u_i) * factors`` over the four links of each node of ``D`` (the bond layer's sum)."""
        bonds = self.bonds

        def term(eta, *factors):
            out = link(eta)
            for factor in factors:
                out = out * factor
            return out

        total = bonds.sum((bonds.padded(u),), term, bonds.per_offset(u.dtype)[1:], bonds.masks(u.dtype, energy=energy))
        return bonds.restrict(total)

    def force(self, u: Float[ArrayLike, "nx ny"]) -> Float[Array, "nx ny"]:
        """``G Laplace_h u`` in Pa/m (force per unit area), zero off ``D``."""
        u = jnp.asarray(u)
        total = self._sum(u, lambda eta: eta, energy=False)
        return self.shear_modulus.astype(u.dtype) / self.grid.cell_area * total

    def energy(self, u: Float[ArrayLike, "nx ny"]) -> Float[Array, ""]:
        """``E_h = (G / 2) sum_links (u_j - u_i)^2`` in J (a link to the collar counted from ``D``)."""
        u = jnp.asarray(u)
        total = self._sum(u, lambda eta: 0.5 * eta * eta, energy=True)  # 1/2 from each end; the collar factor 2
        return 0.5 * self.shear_modulus.astype(u.dtype) * jnp.sum(total)

    def angular_frequency(self, k: Float[ArrayLike, "... 2"]) -> Float[Array, "..."]:  # noqa: UP037 (a jaxtyping shape string, not a quoted annotation)
        """``w(k) = c_s (2 / h) (sin^2(k_x h / 2) + sin^2(k_y h / 2))^(1/2)`` (rad/s), periodic grids."""
        k, h = jnp.asarray(k), self.grid.spacing
        s = jnp.sum(jnp.sin(0.5 * k * h) ** 2, axis=-1)
        return jnp.sqrt(self.shear_modulus / self.density) * (2.0 / h) * jnp.sqrt(s)

    def stable_time_step(self) -> Float[Array, ""]:
        """``dt = 2 / w_max = h / (sqrt(2) c_s)`` in s."""
        return self.grid.spacing / (math.sqrt(2.0) * jnp.sqrt(self.shear_modulus / self.density))


def local_reference(
    local: LocalModel,
    u0,
    v0,
    *,
    dt,
    steps: int,
    save_every: int = 1,
    save="u",
    throw: bool = True,
    allow_unstable: bool = False,
    max_displacement: float | None = None,
    max_energy_residual: float | None = None,
    start_step: int = 0,
    **unsupported,
) -> Solution:
    """Run the :class:`LocalModel` with the velocity-Verlet stepper of :func:`peridax.simulate`.

    Args:
        local: the :class:`LocalModel`.
        u0, v0, dt, steps, save_every, throw, allow_unstable, max_displacement, max_energy_residual,
            start_step: as in :func:`peridax.simulate` (``dt <= local.stable_time_step()``).
        save: what a save keeps, as in :func:`peridax.batch.sweep` (``"state"`` and ``"energies"`` give
            ``E_h = (G / 2) sum_links (u_j - u_i)^2``).
        unsupported: ``body_force``, ``boundary_displacement``, ``irreversible``, ``adjoint``,
            ``history0`` are refused by name.
    Returns:
        A :class:`peridax.Solution` without batch axis (``saved`` as asked).
    """
    if not isinstance(local, LocalModel):
        raise TypeError(f"local must be a peridax.limit.LocalModel, got {type(local).__name__}")
    _checks.refuse(
        "local_reference",
        {k: (None if v == "autodiff" or isinstance(v, AutodiffAdjoint) else v) for k, v in unsupported.items()},
        (),
        "the local wave equation has no loads, collar motion or bond history",
    )
    for name, value in (("throw", throw), ("allow_unstable", allow_unstable)):
        _checks.flag(name, value)
    dtype = _checks.run_dtype({"u0": u0, "v0": v0})
    _checks.field("u0", u0, local.grid.shape)
    _checks.field("v0", v0, local.grid.shape)
    steps, save_every = _checks.steps_and_saves(steps, save_every)
    dt = _checks.time_step(dt, dtype)
    start_step = _checks.integer("start_step", start_step, minimum=0)
    save = check_save(save)
    if not allow_unstable:
        _checks.stable_step(dt, local.stable_time_step, "local_reference", reads=local, what="local.stable_time_step()")
    limits = Limits.make(max_displacement, max_energy_residual, dtype)
    sol = _run_local(
        local,
        jnp.asarray(u0, dtype),
        jnp.asarray(v0, dtype),
        jnp.asarray(dt, dtype),
        steps // save_every,
        save_every,
        save,
        limits,
        jnp.asarray(start_step),
    )
    return report(sol, throw)


class LocalTerm(FieldTerm):
    """The :class:`LocalModel`'s force ``G Laplace_h u`` and energy ``E_h`` as a force term."""

    local: LocalModel
    in_body = None

    @property
    def cell_area(self) -> float:
        return self.local.grid.cell_area

    def density(self, dtype) -> Array:
        return self.local.density.astype(dtype)

    def evaluate(self, u: Array, g: Array | None, history: Array | None) -> tuple[Array, None]:
        return self.local.force(u), None

    def potential(self, u: Array, g: Array | None, history: Array | None) -> Array:
        return self.local.energy(u)


@_compile.jit
def _run_local(local, u0, v0, dt, n_saves, save_every, save, limits, n0):
    return solve(LocalTerm(local), u0, v0, dt, n_saves=n_saves, save_every=save_every, save=save, limits=limits, n0=n0)


# -- exact modes ---------------------------------------------------------------


def wave_vector(grid: Grid, mode: tuple[int, int]) -> Float[Array, " 2"]:
    """``k = 2 pi (k1 / L_x, k2 / L_y)`` (rad/m) of the integer ``mode = (k1, k2)`` on the grid's box."""
    k1, k2 = (_checks.integer(f"mode[{i}]", m, minimum=0) for i, m in enumerate(mode))
    if k1 == k2 == 0:
        raise ValueError("mode must not be (0, 0)")
    lx, ly = grid.extent
    return jnp.asarray([2 * math.pi * k1 / lx, 2 * math.pi * k2 / ly])


def standing_wave(grid: Grid, mode: tuple[int, int], amplitude: float = 1.0) -> Float[Array, "nx ny"]:
    """``phi = A sin(k_x x) sin(k_y y)`` (``cos`` along an axis with ``k = 0``), periodic on the grid's box."""
    k, x = wave_vector(grid, mode), grid.coordinates()
    fx = jnp.sin(k[0] * x[..., 0]) if mode[0] else jnp.ones(grid.shape)
    fy = jnp.sin(k[1] * x[..., 1]) if mode[1] else jnp.ones(grid.shape)
    return amplitude * fx * fy


def verlet_frequency(omega: ArrayLike, dt: ArrayLike) -> Array:
    """Frequency of velocity Verlet on ``u'' = -w^2 u``: ``W = (2 / dt) asin(w dt / 2)`` (rad/s)."""
    return (2.0 / jnp.asarray(dt)) * jnp.arcsin(0.5 * jnp.asarray(omega) * jnp.asarray(dt))


class ModeFrequencies(NamedTuple):
    """Angular frequencies (rad/s) of one standing mode, from the local limit to the stepped discrete run."""

    local: Array  # c_s |k|
    nonlocal_: Array  # continuum peridynamics: material.dispersion(|k|)
    discrete: Array  # the discrete operator: model.angular_frequency(k)
    stepped: Array  # velocity Verlet with dt on the discrete operator


def mode_frequencies(model: Model, mode: tuple[int, int], dt: ArrayLike) -> ModeFrequencies:
    """The four frequencies of ``mode`` that separate nonlocal, spatial and temporal errors."""
    k = wave_vector(model.grid, mode)
    mat = model.material
    discrete = model.angular_frequency(k)
    return ModeFrequencies(
        mat.wave_speed * jnp.linalg.norm(k), mat.dispersion(jnp.linalg.norm(k)), discrete, verlet_frequency(discrete, dt)
    )


def eigenmode_solution(
    model: Model | LocalModel, mode: tuple[int, int], amplitude: float, t: ArrayLike, *, dt: ArrayLike | None = None
) -> Float[Array, "... nx ny"]:
    """Exact linearized solution from ``u0 = standing_wave(mode, amplitude)``, ``v0 = 0``: ``cos(w t) u0``.

    ``w = model.angular_frequency(k)`` (periodic grids); with ``dt``, the Verlet frequency, so that the
    result equals the run of the linearized model at steps ``t / dt`` to round-off.
    """
    if model.grid.boundary != "periodic":
        raise ValueError(f"eigenmode_solution needs a periodic grid; got {model.grid.boundary!r}")
    w = model.angular_frequency(wave_vector(model.grid, mode))
    w = w if dt is None else verlet_frequency(w, dt)
    return jnp.cos(w * jnp.asarray(t))[..., None, None] * standing_wave(model.grid, mode, amplitude)
