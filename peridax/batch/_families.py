"""Families of runs built on :func:`peridax.batch.sweep`: over horizons, over material parameters, over (h, eps) pairs of one ratio."""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..integrate import Solution
from ..model import Grid, Material, Model, Polyline, Polynomial
from ._sweep import sweep


def horizon_sweep(
    material: Material,
    grid: Grid,
    horizons: Sequence[float],
    u0,
    v0,
    *,
    dt,
    steps,
    quadrature: str = "partial_area",
    notch: Polyline | Sequence[Polyline] | None = None,
    **options,
) -> Solution:
    """Runs of ``material`` at each of ``horizons`` (m) on one ``grid``, ``vmap``-ped over one shared stencil.

    Every member uses the offsets of the largest horizon (``stencil_radius``), with
    zero weight past its own (that padding's cost: the doc of :mod:`peridax.batch._sweep`).
    ``notch``: as in :class:`peridax.Model`, one polyline (or list) for every member, cut on the
    shared stencil (the bonds past a member's horizon weigh nothing, cut or not).
    ``options`` are those of :func:`sweep`.
    """
    horizons = _horizons(horizons, grid)
    radius = max(int(math.ceil(eps / grid.spacing + 0.5)) for eps in horizons) if len(horizons) > 1 else None
    first = _model_at(material, horizons[0], grid, quadrature, radius, notch)
    models = [first] + [_model_at(material, eps, grid, quadrature, radius, None) for eps in horizons[1:]]
    if notch is not None:  # one stencil: the first member's cut bonds are every member's
        models = [eqx.tree_at(lambda m: m.bonds.intact, m, first.bonds.intact, is_leaf=lambda x: x is None) for m in models]
    return sweep(models, u0, v0, dt=dt, steps=steps, **options)


def _model_at(material: Material, eps: float, grid: Grid, quadrature: str, radius: int | None, notch) -> Model:
    """The model of ``material`` at horizon ``eps``; a bad notch (or other argument) refused naming ``horizon_sweep``."""
    try:
        return Model(
            eqx.tree_at(lambda m: m.horizon, material, jnp.asarray(eps)), grid, quadrature, stencil_radius=radius, notch=notch
        )
    except (TypeError, ValueError) as error:
        raise type(error)(f"horizon_sweep: {error}") from error


def parameter_sweep(
    model: Model, u0, v0, *, dt, steps, fp0=None, finf=None, density=None, influence_coeffs=None, amplitude=None, **options
) -> Solution:
    """Runs of ``model`` with its parameters replaced member by member, ``vmap``-ped on one grid.

    Args:
        fp0, finf, density: 1-D arrays (one value per member) or ``None`` (keep the model's).
        influence_coeffs: ``(batch, n)`` coefficients of a :class:`Polynomial` ``J`` per member.
        amplitude: 1-D array; member ``i`` starts from ``amplitude[i] * (u0, v0)``.
        options: those of :func:`sweep`.
    A compatible quadrature re-matches ``G_h = G`` for each member's ``J``.
    """
    given = {
        k: v
        for k, v in dict(fp0=fp0, finf=finf, density=density, influence_coeffs=influence_coeffs, amplitude=amplitude).items()
        if v is not None
    }
    if not given:
        raise ValueError("parameter_sweep needs at least one of fp0, finf, density, influence_coeffs, amplitude")
    sizes = {k: len(np.atleast_1d(np.asarray(v)) if k != "influence_coeffs" else np.atleast_2d(v)) for k, v in given.items()}
    batch = max(sizes.values())
    if set(sizes.values()) != {batch}:
        raise ValueError(f"the swept parameters must have one length (the batch); got {sizes}")
    members = [_member(model, i, given) for i in range(batch)]
    scale = jnp.asarray(given.get("amplitude", np.ones(batch)), jnp.result_type(float)).reshape(batch, 1, 1)
    u0, v0 = (scale * jnp.asarray(x) for x in (u0, v0))
    return sweep(members, u0, v0, dt=dt, steps=steps, **options)


def pair_sweep(
    material: Material,
    grids: Sequence[Grid],
    horizons: Sequence[float],
    initial,
    *,
    dt,
    steps,
    quadrature: str = "partial_area",
    **options,
) -> list[Solution]:
    r"""Runs at pairs ``(horizons[i], grids[i])`` of one ratio ``m = eps / h``; compiles once per grid shape.

    At fixed ``m`` the model is scale-invariant: with ``x = h x'``,
    ``rho u_tt = F(u)`` is ``(rho h^2) u_tt = F'(u)`` for the model on unit spacing with
    horizon ``m`` and ``f_inf`` replaced by ``f_inf h`` (every potential is a function of
    ``fp0 s / f_inf``). Pairs whose grids have one shape therefore share one compiled
    program and run as one ``vmap``-ped batch.

    Args:
        initial: ``initial(grid) -> (u0, v0)`` on each dimensional grid.
        dt: one time step (s) for all pairs or one per pair.
        options: those of :func:`sweep`.
    Returns:
        One :class:`Solution` per pair, in order, without a batch axis.
    """
    grids, horizons = list(grids), list(np.atleast_1d(np.asarray(horizons, dtype=float)))
    if not grids or len(grids) != len(horizons):
        raise ValueError(f"grids and horizons must be non-empty and of one length; got {len(grids)} and {len(horizons)}")
    m = horizons[0] / grids[0].spacing
    for i, (g, eps) in enumerate(zip(grids, horizons)):
        _horizons([eps], g)
        if abs(eps / g.spacing - m) > 1e-9 * m:
            raise ValueError(
                f"horizons[{i}] / grids[{i}].spacing = {eps / g.spacing:g} differs from m = {m:g}: pairs need one ratio"
            )
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (len(grids),))
    results: dict[int, Solution] = {}
    for key in dict.fromkeys((g.shape, g.boundary, g._mask) for g in grids):
        group = [i for i, g in enumerate(grids) if (g.shape, g.boundary, g._mask) == key]
        members = [_unit_model(material, grids[i], m, quadrature) for i in group]
        data = [initial(grids[i]) for i in group]
        u0, v0 = (jnp.stack([jnp.asarray(d[j]) for d in data]) for j in (0, 1))
        out = sweep(members, u0, v0, dt=dts[group], steps=steps, **options)
        for b, i in enumerate(group):
            results[i] = jax.tree.map(lambda x: x[b], out)  # noqa: B023 (called within this iteration)
    return [results[i] for i in range(len(grids))]


def _unit_model(material: Material, grid: Grid, m: float, quadrature: str) -> Model:
    h = grid.spacing
    scaled = eqx.tree_at(
        lambda mat: (mat.horizon, mat.density, mat.potential.finf),
        material,
        (jnp.asarray(m), material.density * h * h, material.potential.finf * h),
    )
    unit = Grid(grid.shape, 1.0, grid.boundary, None if grid._mask is None else grid.mask)
    return Model(scaled, unit, quadrature)


def _member(model: Model, i: int, given: dict) -> Model:
    mat = model.material
    pot = type(mat.potential)(fp0=_pick(given, "fp0", i, mat.potential.fp0), finf=_pick(given, "finf", i, mat.potential.finf))
    influence = mat.influence
    if "influence_coeffs" in given:
        influence = Polynomial(np.atleast_2d(given["influence_coeffs"])[i])
    new = Material(pot, influence, mat.horizon, _pick(given, "density", i, mat.density))
    return eqx.tree_at(lambda md: md.material, model, new)  # a compatible quadrature rescales in Model.weights


def _pick(given, name, i, default):
    return default if name not in given else np.atleast_1d(np.asarray(given[name], dtype=float))[i]


def _horizons(horizons, grid: Grid) -> list[float]:
    values = list(np.atleast_1d(np.asarray(horizons, dtype=float)))
    if not values:
        raise ValueError("horizons must hold at least one horizon (m); got an empty list")
    size = min(grid.extent)
    for i, eps in enumerate(values):
        if not (np.isfinite(eps) and grid.spacing <= eps < size):
            raise ValueError(f"horizons[{i}] = {eps:g} must lie in [spacing, body size) = [{grid.spacing:g}, {size:g})")
    return values
