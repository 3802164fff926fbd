r"""Fracture diagnostics of a field ``u`` on a :class:`Model` (docs/physics.md §3-4).

Every function is a pure ``jnp`` function of the model and the field (traceable under
``jit``/``vmap``; ``grad`` where the result is differentiable). Per-bond arrays have shape
``(K, nx, ny)``: entry ``(k, i)`` is the bond from node ``i`` with stencil offset ``o_k``,
so each bond appears twice, once from each end.

* A bond is **broken** (critically stretched) when ``|eta| > sqrt(r) rbar``, when it was
  cut by the model's notch, or, for an irreversible run, when its history says it passed
  critical (``history > 0``, see :func:`peridax.fracture.bond_history`).
* ``damage`` is the paper's weighted fraction ``P(x)`` with the discrete normalization
  ``P = sum_o w_o r_o chi_o / sum_o w_o r_o`` (``w_o = A_o J / eps^3``), so ``P = 1``
  exactly when every bond of ``x`` is broken. A node beside a fully opened straight crack
  has ``P`` equal to the weighted share of its disk beyond the crack (``<= 1/2``).
* ``crack_length`` is a Cauchy-Crofton count over the stencil's directions (see its doc).

Dirichlet models: ``collar=None`` means the collar is at rest. On concrete arrays
``critical_bonds``, ``damage``, ``crack_length`` and ``lefm_energy`` (like
:func:`peridax.crack_set`) accept it only while no bond from ``D`` into the collar is past
critical with the collar at 0, and refuse the call otherwise (pass the collar's displacement,
or zeros of ``model.padded_shape`` when the collar really is at rest). Under ``jit`` the
check cannot run: pass ``collar`` there.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .. import _checks
from ..model import Model, unit_index

Field = Float[ArrayLike, "nx ny"]  # a field on the grid's nodes (m)
MaybeArray = ArrayLike | None  # an optional collar displacement or per-bond history


def _check(model: Model, u: ArrayLike, history: MaybeArray = None) -> Array:
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    _checks.field("u", u, model.grid.shape)
    if history is not None:
        _checks.field("history", history, (len(model.offsets),) + model.grid.shape)
    u = jnp.asarray(u)
    return u if jnp.issubdtype(u.dtype, jnp.floating) else u.astype(jnp.result_type(float))


def _refuse_loose_collar(model: Model, u: Array, collar: MaybeArray, history: MaybeArray) -> None:
    """Refuse ``collar=None`` on a dirichlet model whose bonds into the collar are past critical at rest (module doc)."""
    if collar is not None or model.grid.boundary != "dirichlet" or not _checks.is_concrete((u, history)):
        return
    broken = np.asarray(_critical_jit(model, jnp.asarray(u), jnp.zeros(model.padded_shape, jnp.asarray(u).dtype), history))
    cut = model.bonds.cut()
    if cut is not None:
        broken = broken & ~np.asarray(cut)
    p, (nx, ny) = model.pad, model.grid.shape
    body = np.pad(model.grid.mask, p)
    inside = np.stack([body[p + a : p + a + nx, p + b : p + b + ny] for a, b in model.offsets])
    loose = int(np.sum(broken & ~inside))
    if loose:
        raise ValueError(
            f"collar is required: with the dirichlet collar at rest (collar=None), {loose} bonds from D into the "
            "collar are past their critical stretch, so u is not at rest near the collar; pass "
            "collar=g(t, model.collar_coordinates()) (or zeros of model.padded_shape if the collar is at rest)"
        )


def bond_elongation(model: Model, u: Field, *, collar: MaybeArray = None) -> Float[Array, "K nx ny"]:
    """Relative displacement ``eta_io = u_{i+o} - u_i`` (m) of every bond, ``(K, nx, ny)``."""
    u = _check(model, u)
    return model.bonds.elongation(model.bonds.padded(u, collar))


def bond_critical_stretch(model: Model) -> Float[Array, " K"]:
    """Critical relative displacement ``sqrt(r_o) rbar`` (m) of each stencil offset, ``(K,)``."""
    return model.material.critical_stretch(jnp.asarray(model.bond_length))


def critical_bonds(model: Model, u: Field, *, collar: MaybeArray = None, history: MaybeArray = None) -> Bool[Array, "K nx ny"]:
    """Broken bonds ``(K, nx, ny)``: ``|eta| > sqrt(r) rbar``, cut by the notch, or (``history``) once past critical."""
    u = _check(model, u, history)
    _refuse_loose_collar(model, u, collar, history)
    return _critical(model, u, collar, history)


def _critical(model: Model, u: Array, collar: MaybeArray, history: MaybeArray) -> Array:
    eta = bond_elongation(model, u, collar=collar)
    crit = bond_critical_stretch(model).astype(eta.dtype)[:, None, None]
    return _broken(eta, crit, history, model.bonds.cut()) & model.bonds.present()


_critical_jit = eqx.filter_jit(_critical)  # for the host-side callers: compiled once per model, not op by op


def host_critical_bonds(model: Model, u, *, collar=None, history=None) -> np.ndarray:
    """:func:`critical_bonds` on concrete arrays, compiled (for host-side diagnostics), as a numpy array."""
    u = _check(model, u, history)
    _refuse_loose_collar(model, u, collar, history)
    return np.asarray(_critical_jit(model, u, None if collar is None else jnp.asarray(collar, u.dtype), history))


def _broken(eta: Array, crit: Array, history: MaybeArray, cut: MaybeArray) -> Array:
    """The one rule: past the critical stretch now, past it before (``history > 0``), or cut by the notch."""
    broken = jnp.abs(eta) > crit
    if history is not None:
        broken = broken | (jnp.asarray(history) > 0)
    if cut is not None:
        broken = broken | cut
    return broken


def critical_count(model: Model, u: Field, *, collar: MaybeArray = None, history: MaybeArray = None) -> Int[Array, "nx ny"]:
    """Number of broken bonds at each node (each bond counted at both of its ends)."""
    u = _check(model, u, history)
    ones = jnp.ones(len(model.offsets))
    return jnp.round(_broken_sum(model, u, ones, collar, history)).astype(jnp.int32)


def damage(model: Model, u: Field, *, collar: MaybeArray = None, history: MaybeArray = None) -> Float[Array, "nx ny"]:
    r"""Weighted fraction of broken bonds ``P(x) = sum_o w_o r_o chi_o(x) / sum_o w_o r_o`` in ``[0, 1]``.

    The discrete form of ``(1/(m eps^2)) int chi (r/eps) J(r/eps) dy``, ``m = 2 pi M_2``,
    normalized by its own sum so that a node with every bond broken has ``P = 1``.
    Dimensionless; 0 off ``D``.
    """
    u = _check(model, u, history)
    _refuse_loose_collar(model, u, collar, history)
    c = model.weights * jnp.asarray(model.bond_length)
    return _broken_sum(model, u, c, collar, history) / jnp.sum(c)


def _broken_sum(model: Model, u: Array, coefficient: Array, collar, history) -> Array:
    """``sum_o coefficient_o chi_o(x)`` over the bonds of ``x`` in ``D`` (``chi_o``: broken), one fused pass.

    The same bonds as :func:`critical_bonds` without its ``(K, nx, ny)`` field, in the force's
    kernel (the bond layer's fused sum) without an exponential (cost in docs/fracture.md). ``u`` is checked.
    """
    dtype = jnp.result_type(u.dtype, coefficient.dtype, float)
    bonds = model.bonds
    per_bond = {"history": history, "cut": bonds.cut()}
    given = [name for name, a in per_bond.items() if a is not None]
    per_offset = [jnp.asarray(coefficient, dtype), bond_critical_stretch(model).astype(u.dtype)] + [
        jnp.asarray(per_bond[k]) for k in given
    ]
    masks = bonds.masks(jnp.bool_)

    def bond(eta, c, crit, *rest):
        fields = dict(zip(given, rest))
        broken = _broken(eta, crit, fields.get("history"), fields.get("cut"))
        for exists in rest[len(given) :]:  # the bond's other end exists
            broken = broken & exists
        return jnp.where(broken, c, 0.0)

    total = bonds.sum((bonds.padded(u, collar),), bond, tuple(per_offset), masks, jnp.zeros(u.shape, dtype))
    return bonds.restrict(total)


def unstable_neighborhoods(
    model: Model, u: Field, *, reference_length: float | Array, collar: MaybeArray = None, history: MaybeArray = None
) -> Bool[Array, "nx ny"]:
    """Centroids of unstable neighbourhoods: ``P(x) > sqrt(eps / L)``, ``L = reference_length`` (m) > 0."""
    _checks.positive("reference_length", reference_length)
    P = damage(model, u, collar=collar, history=history)
    return P > jnp.sqrt(model.material.horizon / jnp.asarray(reference_length)).astype(P.dtype)


def unstable_area(
    model: Model, u: Field, *, reference_length: float | Array, collar: MaybeArray = None, history: MaybeArray = None
) -> Float[Array, ""]:
    """Area (m^2) of the set of unstable centroids: ``h^2`` times their number."""
    unstable = unstable_neighborhoods(model, u, reference_length=reference_length, collar=collar, history=history)
    return model.grid.cell_area * jnp.sum(unstable, dtype=jnp.result_type(float))


class Nucleation(eqx.Module):
    """Nucleation condition ``A_nu(x)`` over a set of directions, and its maximum at every node.

    ``a`` is ``(n, nx, ny)`` for the ``n`` directions ``angles`` (rad; ``nu = (cos, sin)``);
    ``a_max`` the maximum over directions (units of density / s^2: ``rho delta_tt = A_nu delta``),
    ``direction`` the maximizing unit vector ``(nx, ny, 2)``, ``can_nucleate`` where ``a_max > 0``.
    ``A_nu`` is piecewise constant in ``nu`` (it changes only when the half-disk's edge passes
    a bond direction of the stencil), so its maximum is a plateau of directions; ``direction``
    is the plateau's centre (the normalized mean of the maximizing ``nu``).
    """

    angles: Float[Array, " n"]
    a: Float[Array, "n nx ny"]
    a_max: Float[Array, "nx ny"]
    direction: Float[Array, "nx ny 2"]
    can_nucleate: Bool[Array, "nx ny"]


def _angles(directions) -> np.ndarray:
    if isinstance(directions, (int, np.integer)) and not isinstance(directions, bool):
        n = _checks.integer("directions", directions, minimum=1)
        return 2.0 * math.pi * np.arange(n) / n
    a = np.asarray(directions, dtype=np.float64)
    if a.ndim != 1 or a.size < 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"directions must be an integer >= 1 or a 1-D array of >= 1 finite angles (rad), got {directions!r}")
    return a


def nucleation(model: Model, u: Field, *, directions: int | ArrayLike = 36, collar: MaybeArray = None) -> Nucleation:
    r"""The paper's nucleation condition ``A_nu(x)`` (docs/physics.md §3) for ``directions`` (count over a full turn, or angles).

    ``A_nu = -(1/2)[int_{xi.nu_perp > 0} eps^2 W''(u(x + eps xi) - u(x)) dxi
    + int_{xi.nu_perp <= 0} eps^2 W''(u(x) - u(x - eps xi)) dxi]`` with
    ``eps^2 W'' = (2 / (eps r)) J (f'(s) + 2 s f''(s))``, ``s = eta^2 / r``. ``W''`` is even in
    ``eta``, so both integrals run over the bonds from ``x`` into the half disk on the
    ``nu_perp = (-sin, cos)`` side (weight 1, and 1/2 on the line): ``nu`` and ``-nu`` differ,
    hence a full turn of directions. Quadrature ``dxi = A_o h^2 / eps^2``; missing bonds drop out.
    The half-disk sums for all directions are one ``(n, K) x (K, nx ny)`` matrix product.
    """
    u = _check(model, u)
    theta = _angles(directions)
    pot = model.material.potential
    bonds = model.bonds
    U = bonds.padded(u, collar)
    centre = bonds.centre(U)
    r = jnp.asarray(model.bond_length, u.dtype)
    coef = (2.0 * model.weights / r).astype(u.dtype)  # A_o h^2 J / eps^2 * 2 / (eps r), compatible factor included
    intact = bonds.present() if bonds.intact is None else bonds.present() & bonds.intact

    def bond_stiffness(shifted, r_o, c_o, keep):  # eps^2 W'' of the bonds of one offset: f'(s) and f''(s) from one exponential
        eta = shifted - centre
        s = eta * eta / r_o
        g, dg_ds = jax.jvp(pot.d1, (s,), (jnp.ones_like(s),))
        return jnp.where(keep, c_o * (g + 2.0 * s * dg_ds), 0.0)

    half_disks = jnp.asarray(_half_disk_weights(model.offsets, model.bond_length, theta), u.dtype)  # (n, K)
    stiffness = bonds.per_bond(bond_stiffness, (U,), (r, coef, intact))
    a = jnp.tensordot(half_disks, stiffness, axes=1)  # one matrix product (BLAS), (n, nx, ny)
    a_max = _elementwise_max(list(a))
    return Nucleation(jnp.asarray(theta, u.dtype), a, a_max, _plateau_centre(a, a_max, theta), a_max > 0)


def _half_disk_weights(offsets: np.ndarray, length: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``(n, K)`` weights with ``A_nu = sum_o weight[nu, o] eps^2 W''_o``: ``-1`` for the bonds with
    ``o . nu_perp > 0``, ``-1/2`` on the line ``o . nu_perp = 0``, 0 behind it.
    """
    side = np.stack([-np.sin(theta), np.cos(theta)], axis=-1) @ offsets.T  # (n, K)
    tie = 1e-9 * length[None, :]
    return -0.5 * ((side > tie).astype(float) + (side >= -tie))


def _elementwise_max(fields) -> Array:
    """Maximum over a sequence of fields as a chain of ``maximum`` (XLA's CPU reduction over a
    leading axis is much slower; ``benchmarks/fracture.py`` times both)."""
    return functools.reduce(jnp.maximum, fields)


def _plateau_centre(a: Array, a_max: Array, theta: np.ndarray) -> Array:
    """Unit vector at the centre of the set of maximizing directions (the first maximizer where it has no centre)."""
    floor = a_max - 1e-9 * _elementwise_max(jnp.abs(a_d) for a_d in a)
    mx, my, count = jnp.zeros_like(a_max), jnp.zeros_like(a_max), jnp.zeros_like(a_max)
    fx, fy, found = jnp.zeros_like(a_max), jnp.zeros_like(a_max), jnp.zeros(a_max.shape, bool)
    for d, th in enumerate(theta):  # elementwise over directions: fuses into one pass
        on = a[d] >= floor
        mx, my, count = mx + jnp.where(on, math.cos(th), 0.0), my + jnp.where(on, math.sin(th), 0.0), count + on
        first = on & ~found
        fx, fy, found = jnp.where(first, math.cos(th), fx), jnp.where(first, math.sin(th), fy), found | on
    norm = jnp.hypot(mx, my)
    ok = norm > 1e-6 * count
    safe = jnp.where(ok, norm, 1.0)
    return jnp.stack([jnp.where(ok, mx / safe, fx), jnp.where(ok, my / safe, fy)], axis=-1)


def _crofton_weights(offsets: np.ndarray, h: float) -> np.ndarray:
    r"""Per-offset weights ``c_o`` (m) with ``length ~ sum_o c_o N_o`` for broken-bond counts ``N_o``.

    Offset ``o = j e`` (``e`` primitive, ``j = gcd``) probes the lattice lines along ``e``;
    a curve crosses ``|e| / h`` of them per unit of its projection, so Cauchy-Crofton
    ``L = (1/2) int_0^pi int n(theta, p) dp dtheta`` becomes
    ``c_o = h dtheta_e / (2 |e| j n_e)``: ``dtheta_e`` the Voronoi width of ``e``'s direction
    among the stencil's directions mod pi, ``n_e`` the number of offsets along ``e`` (both
    signs: each bond is seen from both ends), ``1/j`` because a bond ``j`` times longer is
    crossed ``j`` times as often.
    """
    o = np.asarray(offsets)
    j = np.gcd(np.abs(o[:, 0]), np.abs(o[:, 1]))
    e = o // j[:, None]
    theta = np.mod(np.arctan2(e[:, 1], e[:, 0]), math.pi)
    theta = np.where(np.isclose(theta, math.pi), 0.0, theta)
    unique = np.unique(np.round(theta, 12))
    key = np.searchsorted(unique, np.round(theta, 12))
    ext = np.concatenate([unique[-1:] - math.pi, unique, unique[:1] + math.pi])
    width = 0.5 * (ext[2:] - ext[:-2])
    count = np.bincount(key, minlength=len(unique))
    return h * width[key] / (2.0 * np.hypot(e[:, 0], e[:, 1]) * j * count[key])


def crack_length(model: Model, u: Field, *, collar: MaybeArray = None, history: MaybeArray = None) -> Float[Array, ""]:
    r"""Length (m) of the jump set, by a Cauchy-Crofton count of broken bonds over the stencil's directions.

    ``L = sum_o c_o N_o`` with ``N_o`` the number of broken bonds of offset ``o`` and
    ``c_o = h dtheta_e / (2 |e| j n_e)`` (see :func:`_crofton_weights`): each direction of
    the stencil is a family of lattice lines, and ``(1/2) sum_e dtheta_e (crossings of e)``
    is the Crofton integral with the angular rule of the stencil's directions. For a straight
    crack the angular rule's error is below 1% at m = 3 and shrinks as m grows (more
    directions); a bond counts only when broken, so a crack whose opening is below critical
    near its tip is counted up to where it is open.
    """
    u = _check(model, u, history)
    _refuse_loose_collar(model, u, collar, history)
    c = jnp.asarray(_crofton_weights(model.offsets, model.grid.spacing), jnp.result_type(float))
    return jnp.sum(_broken_sum(model, u, c, collar, history))


def lefm_energy(model: Model, u: Field, *, collar: MaybeArray = None, history: MaybeArray = None) -> Float[Array, ""]:
    r"""Griffith energy ``(G_h/2) int_{D \ crack} |grad u|^2 + G_c,h * crack_length`` in J (per unit thickness).

    A dirichlet model's ``collar=None`` is checked by the ``crack_length`` it calls (module doc).

    The bulk term is ``(G_h/2) sum (u_j - u_i)^2`` over nearest-neighbour edges that are
    not broken (each edge once; edges from ``D`` into a dirichlet collar included), which is
    ``(G_h / 2) int |grad u|^2`` to second order off the crack. ``G_h``, ``G_c,h`` are the
    model's discrete modulus and release rate.
    """
    u = _check(model, u, history)
    bonds = model.bonds
    U = bonds.padded(u, collar)
    centre = bonds.centre(U)
    crit = bond_critical_stretch(model).astype(u.dtype)
    present, cut = bonds.present(), bonds.cut()
    bulk = jnp.zeros((), u.dtype)
    for o in ((1, 0), (0, 1), (-1, 0), (0, -1)):  # each edge once: the backward ones only into the collar
        k = unit_index(model.offsets, o)
        eta = bonds.shifted(U, o) - centre
        once = present[k] if o[0] + o[1] > 0 else present[k] & ~bonds.shifted(bonds.inside, o)
        broken = _broken(eta, crit[k], None if history is None else jnp.asarray(history)[k], None if cut is None else cut[k])
        bulk = bulk + jnp.sum(jnp.where(once & ~broken, eta**2, 0.0))
    length = crack_length(model, u, collar=collar, history=history)
    return 0.5 * model.shear_modulus.astype(u.dtype) * bulk + model.energy_release_rate.astype(u.dtype) * length
