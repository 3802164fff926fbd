r"""The discrete model: energy and force on a uniform grid (docs/physics.md §5).

With ``w_o = A_o J(|o| h / eps) / eps^3`` (units 1/m) and ``eta_io = u_{i+o} - u_i``,

    PD_h(u) = h^2 sum_{i in D ∪ C} sum_o c_io w_o f(eta_io^2 / (|o| h)),

where ``c_io = 1`` for pairs with both ends in ``D``, ``c_io = 2`` from the
``D`` end of a pair with its other end in the collar ``C`` (and 0 from the
collar end), and ``c_io = 0`` for pairs with a void end. This is the
collar-energy convention of docs/physics.md §1: ``x`` ranges over ``D ∪ C``,
pairs with both ends in the collar are left out. The force per unit area is

    F_i = -(1/h^2) dPD_h/du_i = 4 sum_o w_o f'(eta_io^2 / (|o| h)) eta_io / (|o| h)

for ``i`` in ``D`` (the sum over existing neighbours), so ``F = -grad PD_h / h^2``
holds to round-off. Both are sums over the static stencil of shifted slices
of one padded field, one fused pass over the grid per group of offsets
(:meth:`peridax.model._bonds.Bonds.sum`, reached as ``model.bonds``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _checks
from ._bonds import Bonds
from ._grid import Grid
from ._material import Material
from ._segments import polylines
from ._stencil import COMPATIBLE_SUFFIX, QUADRATURES, build_stencil

Polyline = ArrayLike | Sequence[Sequence[float]]  # points (x, y) in m: an (n, 2) array or nested lists


class Model(eqx.Module):
    """Material + grid + quadrature: the discrete peridynamic model.

    Args:
        material: the continuum :class:`Material` (its horizon must be concrete).
        grid: the :class:`Grid` of ``D`` and its boundary kind.
        quadrature: ``"partial_area"`` (default), ``"full"``, or either with the suffix
            ``"_compatible"``: weights scaled by ``G / G_h`` (in :attr:`weights`, so for any
            material swapped in) so that ``shear_modulus`` equals ``material.shear_modulus``
            at every ``m`` (see :mod:`peridax.model._stencil`).
        stencil_radius: optional larger stencil reach (nodes), so that models of
            several horizons share one set of offsets and can be stacked for ``vmap``.
        notch: optional polyline ``(n, 2)`` (m), or a list of polylines: geometric pre-cracks; the
            bonds crossing them are removed (:func:`peridax.model._segments.cut_bonds`). Costs nothing when ``None``.

    A grid whose working set exceeds the machine's memory is refused before anything is allocated.
    """

    material: Material
    grid: Grid = eqx.field(static=True)
    quadrature: str = eqx.field(static=True)
    bonds: Bonds  # the bond layer: offsets, padding, masks and the notch's (K, nx, ny) field (an array leaf)
    area: Float[Array, " K"]  # raw A_o / h^2, differentiable so that horizon sweeps can stack models

    def __init__(
        self,
        material: Material,
        grid: Grid,
        quadrature: str = "partial_area",
        *,
        stencil_radius: int | None = None,
        notch: Polyline | Sequence[Polyline] | None = None,
    ):
        if not isinstance(material, Material):
            raise TypeError(f"material must be a peridax.Material, got {type(material).__name__}")
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be a peridax.Grid, got {type(grid).__name__}")
        _checks.choice("quadrature", quadrature, QUADRATURES)
        _checks.scalar("material.horizon", material.horizon)
        if not _checks.is_concrete(material.horizon):
            raise ValueError("material.horizon must be concrete when a Model is built (build models outside jit)")
        eps, h = float(material.horizon), grid.spacing
        if eps < h:
            raise ValueError(f"horizon must be >= spacing (m = horizon / spacing >= 1); got horizon={eps:g}, spacing={h:g}")
        if eps >= min(grid.extent):
            raise ValueError(f"horizon must be smaller than the body's extent {min(grid.extent):g}; got {eps:g}")
        stencil = build_stencil(eps / h, quadrature, radius=stencil_radius)
        self.material, self.grid, self.quadrature = material, grid, quadrature
        self.bonds = Bonds(grid, stencil.offsets, () if notch is None else polylines(notch, "notch"))
        self.area = jnp.asarray(stencil.area, dtype=jnp.result_type(float))
        if _checks.is_concrete(material) and not float(jnp.sum(self.weights)) > 0:
            raise ValueError(
                f"the stencil at m = horizon / spacing = {eps / h:g} sees no bond with J > 0 "
                f"(every bond sits at or past the horizon); use a larger horizon / spacing"
            )

    def __hash__(self) -> int:
        """Hash of the static structure (grid, quadrature, stencil, families), consistent with ``==``.

        Equinox hashes a module by its fields, and arrays are unhashable; this hash leaves the
        array leaves out (equal models have equal structure), so a bound method such as
        ``model.force`` can be passed to ``jax.jit``, which hashes the function it compiles.
        """
        return hash(jax.tree.structure(self))

    # -- geometry -------------------------------------------------------------

    @property
    def offsets(self) -> np.ndarray:
        """Integer offsets ``(K, 2)`` of the stencil."""
        return self.bonds.offsets

    @property
    def pad(self) -> int:
        """Width in nodes of the padding (and of the dirichlet collar)."""
        return self.bonds.pad

    @property
    def padded_shape(self) -> tuple[int, int]:
        """Shape of the grid with its padding: the shape of a collar displacement."""
        return self.bonds.padded_shape

    @property
    def bond_length(self) -> np.ndarray:
        """Bond lengths ``|o| h`` in m, ``(K,)``."""
        return self.bonds.length

    @property
    def weights(self) -> Float[Array, " K"]:
        """``w_o = c A_o J(|o| h / eps) / eps^3`` in 1/m (``J`` clipped at zero past the horizon).

        ``c = 1``, or for a ``*_compatible`` quadrature ``c = G / G_h`` of the raw areas
        (``G = material.shear_modulus``), so that ``G_h = G`` for whatever material the model holds.
        """
        eps, length = self.material.horizon, jnp.asarray(self.bond_length)
        w = self.area * self.grid.cell_area * self.material.influence.extension(length / eps) / eps**3
        if self.quadrature.endswith(COMPATIBLE_SUFFIX):  # moment matching: G_h = G at every m
            w = w * (self.material.shear_modulus / (self.material.potential.fp0 * jnp.sum(w * length)))
        return w

    def collar_coordinates(self) -> Float[Array, "px py 2"]:
        """Positions of the padded grid's nodes, where a collar displacement ``g(t, x)`` is evaluated."""
        return self.grid.coordinates(pad=self.pad)

    # -- the two kernels ------------------------------------------------------

    def energy(self, u: Float[ArrayLike, "nx ny"], collar: Float[ArrayLike, "px py"] | None = None) -> Float[Array, ""]:
        """Strain energy ``PD_h(u)`` in J (per unit thickness); ``collar`` is the collar's displacement (dirichlet)."""
        u = _as_field(u, self.grid.shape)
        potential, w = cast_floating((self.material.potential, self.weights), u.dtype)
        bonds = self.bonds

        def bond(eta, w_o, inv_r, *factors):
            term = w_o * potential(eta * eta * inv_r)
            for factor in factors:
                term = term * factor
            return term

        total = bonds.sum((bonds.padded(u, collar),), bond, (w,) + bonds.per_offset(u.dtype), bonds.masks(u.dtype, energy=True))
        return self.grid.cell_area * jnp.sum(bonds.restrict(total))

    def force(self, u: Float[ArrayLike, "nx ny"], collar: Float[ArrayLike, "px py"] | None = None) -> Float[Array, "nx ny"]:
        """Force per unit area ``F(u) = -grad PD_h(u) / h^2`` in Pa/m; zero off ``D``."""
        u = _as_field(u, self.grid.shape)
        potential, w = cast_floating((self.material.potential, self.weights), u.dtype)
        bonds = self.bonds
        inv_length, *intact = bonds.per_offset(u.dtype)

        @jax.checkpoint  # reverse mode recomputes the bonds instead of storing ~4 K fields per call
        def kernel(U, potential, w, *intact):
            def bond(eta, w_o, inv_r, *factors):
                term = potential.scaled_d1(eta * eta, inv_r, 4.0 * w_o * inv_r) * eta
                for factor in factors:
                    term = term * factor
                return term

            return bonds.sum((U,), bond, (w, inv_length) + intact, bonds.masks(u.dtype))

        return bonds.restrict(kernel(bonds.padded(u, collar), potential, w, *intact))

    # -- discrete constants ---------------------------------------------------

    @property
    def shear_modulus(self) -> Float[Array, ""]:
        """Discrete ``G_h = f'(0) sum_o w_o |o| h`` in Pa: the modulus a linear field ``u = g . x`` sees."""
        return self.material.potential.fp0 * jnp.sum(self.weights * jnp.asarray(self.bond_length))

    @property
    def wave_speed(self) -> Float[Array, ""]:
        """Discrete long-wave speed ``c_h = sqrt(G_h / rho)`` in m/s: ``lim_{k -> 0} w_h(k) / |k|``."""
        return jnp.sqrt(self.shear_modulus / self.material.density)

    @property
    def energy_release_rate(self) -> Float[Array, ""]:
        """Discrete ``G_c,h = f_inf sum_o w_o |o_y| h`` in J/m^2: energy per length of a fully opened crack along x."""
        oy = np.abs(self.offsets[:, 1]) * self.grid.spacing
        return self.material.potential.finf * jnp.sum(self.weights * jnp.asarray(oy))

    def angular_frequency(self, k: Float[ArrayLike, "... 2"]) -> Float[Array, "..."]:  # noqa: UP037 (a jaxtyping shape string, not a quoted annotation)
        """Angular frequency ``w_h(k)`` (rad/s) of the discrete linearized model for wave *vectors* ``k`` (rad/m), shape ``(..., 2)``.

        ``rho w_h(k)^2 = 4 f'(0) sum_o (w_o / (|o| h)) (1 - cos(k . o h))``. The grid makes it
        depend on the direction of ``k``; :meth:`Material.dispersion` is the continuum's ``w(|k|)``.
        """
        return jnp.sqrt(self.material.potential.fp0 * _symbol(self, jnp.asarray(k)) / self.material.density)

    def stable_time_step(self) -> Float[Array, ""]:
        """Largest stable ``dt = 2 / w_max`` of velocity Verlet for the linearized model, in s.

        ``w_max`` is the maximum of :meth:`angular_frequency` over the Brillouin zone
        ``[-pi/h, pi/h]^2`` (grid search refined three times). The softening branch
        (``f'' < 0``) only lowers the stiffness, so the bound holds for the
        nonlinear model; Dirichlet and free boundaries only lower the spectrum.
        One compiled program per model structure (grid, stencil, families), which every
        run's step check calls, rather than an op-by-op evaluation.
        """
        return _stable_time_step(self)


@eqx.filter_jit
def _stable_time_step(model: Model) -> Array:
    """:meth:`Model.stable_time_step` (its doc), jitted."""
    h = model.grid.spacing
    centre, half = jnp.array([0.5, 0.5]) * math.pi / h, 0.5 * math.pi / h
    best = jnp.asarray(0.0)
    for n in (33, 9, 9, 9):
        ticks = jnp.linspace(-1.0, 1.0, n) * half
        kx, ky = jnp.meshgrid(centre[0] + ticks, centre[1] + ticks, indexing="ij")
        k = jnp.clip(jnp.stack([kx.ravel(), ky.ravel()], axis=-1), 0.0, math.pi / h)
        s = _symbol(model, k)
        centre, best = k[jnp.argmax(s)], jnp.maximum(best, jnp.max(s))
        half = 2.0 * half / (n - 1)
    omega_max = jnp.sqrt(model.material.potential.fp0 * best / model.material.density)
    return 2.0 / omega_max


@eqx.filter_jit
def energy(model: Model, u: Float[ArrayLike, "nx ny"], collar: Float[ArrayLike, "px py"] | None = None) -> Float[Array, ""]:
    """``PD_h(u)`` in J per unit thickness (:meth:`Model.energy`) as a pure, jitted function of ``(model, u, collar)``."""
    return model.energy(u, collar)


@eqx.filter_jit
def force(model: Model, u: Float[ArrayLike, "nx ny"], collar: Float[ArrayLike, "px py"] | None = None) -> Float[Array, "nx ny"]:
    """``F(u) = -grad PD_h(u) / h^2`` in Pa/m (:meth:`Model.force`) as a pure, jitted function of ``(model, u, collar)``."""
    return model.force(u, collar)


def _as_field(u: ArrayLike, shape: tuple[int, ...] | None = None) -> Array:
    """``u`` as a floating array, checked against the grid's ``shape`` (static, so also under ``jit``)."""
    u = jnp.asarray(u)
    if shape is not None and u.shape != tuple(shape):
        raise ValueError(f"u must have shape {tuple(shape)} (the grid's shape), got {u.shape}")
    return u if jnp.issubdtype(u.dtype, jnp.floating) else u.astype(jnp.result_type(float))


def cast_floating(tree, dtype):
    """Floating leaves of ``tree`` cast to ``dtype``: a float32 field runs in float32 under x64 too."""
    return jax.tree.map(lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x, tree)


def _symbol(model: Model, k: Array) -> Array:
    """``4 sum_o (w_o / (|o| h)) (1 - cos(k . o h))`` for ``k`` of shape ``(..., 2)``."""
    oh = jnp.asarray(model.offsets * model.grid.spacing, dtype=k.dtype)
    phase = k @ oh.T
    coef = 4.0 * model.weights / jnp.asarray(model.bond_length)
    return jnp.sum(coef * 2.0 * jnp.sin(0.5 * phase) ** 2, axis=-1)
