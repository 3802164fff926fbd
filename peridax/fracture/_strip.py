r"""Griffith threshold of the discrete fixed-grip strip (docs/physics.md §2, §5, §6).

A strip of height ``H = n_y h``, long in x, with its dirichlet collar held at ``+U`` above
``y = H`` and ``-U`` below ``y = 0``. For a field that does not depend on x (in the body and
in the collar), the energy of a dirichlet model of ``n_x`` columns is affine in ``n_x`` once
``n_x >= p`` (``p`` the stencil's reach): a bond leaving through a side reaches the side collar
from ``|o_x|`` columns whatever ``n_x``, so the side collars add a constant. The energy per unit
length is then the model's own energy, its collar convention included (``c_io = 2`` from the
body's end of a body-collar pair, pairs inside the collar left out):

    e(u; U) = (PD_h[n_x + 1 columns] - PD_h[n_x columns]) / h
            = h sum_j sum_o c_jo w_o f((u_{j+o_y} - u_j)^2 / (|o| h))      (J/m^2, per unit thickness),

with ``u_{j+o_y} = +-U`` past the faces and ``c_jo = 2`` there (:func:`strip_energy`; the
grid has one boundary kind, so the strip cannot be periodic in x and dirichlet in y).

Two equilibria of ``e`` over the column ``u_j`` (Newton in float64):

* ``E_0(U)``: the uncracked strip, from ``u = U (2y/H - 1)``; the constant collar bends the
  profile within ``eps`` of the faces, and ``f``'s concavity softens it;
* ``E_c(U)``: the crack along ``y = H/2`` fully opened, from ``u = U sign(y - H/2)``: each half
  sheared rigidly to its collar (no bond into the collar stretched), the bonds across the
  midline at ``eta = 2U``, storing ``f(4 U^2 / r)``; ``E_c -> G_c,h`` as ``f -> f_inf``.

The discrete threshold ``U_c,h`` solves ``E_0(U) = E_c(U)`` (Newton in ``U``, with
``dE/dU = de/dU`` at the equilibrium). As ``eps/H -> 0``, ``E_0 -> 2 G_h U^2 / H`` and
``E_c -> G_c,h``, so ``G0,h = 2 G_h U_c,h^2 / H -> G_c,h``, the LEFM threshold of the
discrete constants.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..model import Grid, Model

_TOL = 4e-16  # relative step at which the Newton iterations stop (float64 round-off)
_ITERATIONS = 60


def _check_strip(model) -> None:
    if not isinstance(model, Model):
        raise TypeError(f"model must be a peridax.Model, got {type(model).__name__}")
    if model.grid.boundary != "dirichlet" or model.grid.is_masked:
        raise ValueError(
            f"model.grid must be an unmasked dirichlet grid (the strip's collar holds the load), "
            f"got boundary {model.grid.boundary!r}{', masked' if model.grid.is_masked else ''}"
        )
    ny = model.grid.shape[1]
    if ny % 2:
        raise ValueError(f"model.grid.shape[1] must be even (the crack line y = H/2 runs between node rows), got {ny}")


def _float64(model: Model) -> Model:
    return jax.tree.map(lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(jnp.result_type(a), jnp.floating) else a, model)


def _column_model(model: Model) -> Model:
    """A float64 dirichlet model of ``p + 1`` columns (``p + 1 > eps / h``) with the strip's material, ``h``, ``n_y``, quadrature."""
    (_, ny), h = model.grid.shape, model.grid.spacing
    return _float64(Model(model.material, Grid((model.pad + 1, ny), h, "dirichlet"), model.quadrature))


def strip_energy(model: Model, load, column):
    """``e(u; U) = h sum_j sum_o c_jo w_o f((u_{j+o_y} - u_j)^2 / (|o| h))`` in J/m^2 of an x-invariant strip.

    ``column`` ``(n_y,)`` (m) is the field of every column, ``load`` ``U`` (m) the collar's value
    above the strip (``-U`` below); ``c_jo = 2`` where ``j + o_y`` lies in the collar, else 1
    (the model's collar convention): ``(PD_h[n_x + 1 columns] - PD_h[n_x columns]) / h`` of the
    same field for any ``n_x >= p``.
    """
    p, oy = model.pad, model.offsets[:, 1]
    ny = column.shape[0]
    ends = jnp.ones(p, column.dtype)
    padded = jnp.concatenate([-load * ends, column, load * ends])
    j = np.arange(ny)
    other = p + j[None, :] + oy[:, None]  # (K, n_y) index of the far end in the padded column
    eta = padded[other] - column[None, :]
    count = 1.0 + ((other < p) | (other >= p + ny))
    r = jnp.asarray(model.bond_length, column.dtype)[:, None]
    w = model.weights.astype(column.dtype)[:, None]
    return model.grid.spacing * jnp.sum(count * w * model.material.potential(eta * eta / r))


@eqx.filter_jit
def _derivatives(model: Model, load, column):
    """``e``, ``de/dU``, ``de/du`` and ``d^2e/du^2`` of :func:`strip_energy` at ``(U, u)``."""
    e = lambda U, u: strip_energy(model, U, u)  # noqa: E731
    value, (slope, gradient) = jax.value_and_grad(e, argnums=(0, 1))(load, column)
    return value, slope, gradient, jax.hessian(e, argnums=1)(load, column)


def _at(model: Model, load: float, column: np.ndarray) -> list[np.ndarray]:
    """:func:`_derivatives` on float64 arguments of fixed types (one compilation per model)."""
    return [np.asarray(a) for a in _derivatives(model, jnp.asarray(load, jnp.float64), jnp.asarray(column, jnp.float64))]


class _Branch:
    """Newton on the column for one equilibrium branch, warm-started from the last solution."""

    def __init__(self, model: Model, start: np.ndarray):
        self.model, self.shape = model, start
        self.load: float | None = None
        self.u: np.ndarray | None = None

    def solve(self, load: float) -> tuple[np.ndarray, float, float]:
        """Equilibrium column ``u`` (m) at ``load`` (m), its ``e`` and ``de/dU``; refuses a branch that is not a strict minimum."""
        u = self.shape * load if self.u is None or self.load is None else self.u * (load / self.load)
        for _ in range(_ITERATIONS):
            value, slope, gradient, hessian = _at(self.model, load, u)
            try:
                step = np.linalg.solve(hessian, gradient)
            except np.linalg.LinAlgError:
                break
            u = u - step
            if np.max(np.abs(step)) <= _TOL * abs(load):
                break
        if not (np.all(np.isfinite(u)) and np.linalg.eigvalsh(hessian).min() > 0):
            raise ValueError(
                f"the strip has no stable equilibrium on the branch from {np.round(self.shape[:2], 3).tolist()}... at U = {load:g} m: "
                "the horizon is too large for the height (use more nodes across, model.grid.shape[1])"
            )
        self.load, self.u = load, u
        value, slope, *_ = _at(self.model, load, u)
        return u, float(value), float(slope)


def strip_threshold(model: Model) -> dict:
    """Griffith threshold ``U_c,h`` (m) of the discrete fixed-grip strip: ``E_0(U) = E_c(U)`` (module doc).

    The strip has the model's material, quadrature, spacing ``h`` and ``n_y = model.grid.shape[1]``
    nodes across (even), height ``H = n_y h``; ``model`` must be on an unmasked dirichlet grid
    (its ``n_x`` and notch are not used). Runs in float64 whatever ``jax_enable_x64`` says.

    Returns a dict: ``load`` (``U_c,h``, m), ``height`` (m), ``horizon_over_height``,
    ``uncracked_energy``, ``cracked_energy`` (``E_0``, ``E_c`` at ``U_c,h``, J/m^2),
    ``threshold_residual`` (``(E_0 - E_c) / E_c``), ``G0_h`` (``2 G_h U_c,h^2 / H``) and
    ``G0`` (``2 G U_c,h^2 / H``) in J/m^2, the constants ``G_h``, ``G`` (Pa), ``G_c_h``,
    ``G_c`` (J/m^2), ``lefm_load`` (``sqrt(G_c,h H / (2 G_h))``, m), ``max_stretch_ratio``
    (largest ``|eta| / (sqrt(r) rbar)`` of the uncracked strip at ``U_c,h``), the columns
    ``uncracked``, ``cracked`` (m, ``(n_y,)``) and ``y`` (m), and ``iterations``.
    """
    _check_strip(model)
    with jax.enable_x64(True):
        return _threshold(model)


def _threshold(model: Model) -> dict:
    column = _column_model(model)
    h, ny = model.grid.spacing, model.grid.shape[1]
    H, y = ny * h, (np.arange(ny) + 0.5) * h
    G_h, G_c_h = float(column.shear_modulus), float(column.energy_release_rate)
    intact = _Branch(column, 2.0 * y / H - 1.0)
    opened = _Branch(column, np.sign(y - 0.5 * H))
    lefm = math.sqrt(G_c_h * H / (2.0 * G_h))
    U = lefm
    for iterations in range(1, _ITERATIONS + 1):  # noqa: B007 (the count is reported)
        (u0, E0, slope0), (uc, Ec, slopec) = intact.solve(U), opened.solve(U)
        step = (E0 - Ec) / (slope0 - slopec)
        U -= step
        if abs(step) <= _TOL * U:
            break
    else:
        raise ValueError(f"the strip's threshold did not converge in {_ITERATIONS} Newton steps (last step {step:g} m)")
    (u0, E0, _), (uc, Ec, _) = intact.solve(U), opened.solve(U)
    material = column.material
    return dict(
        load=U,
        height=H,
        horizon_over_height=float(material.horizon) / H,
        uncracked_energy=E0,
        cracked_energy=Ec,
        threshold_residual=(E0 - Ec) / Ec,
        G0_h=2.0 * G_h * U**2 / H,
        G0=2.0 * float(material.shear_modulus) * U**2 / H,
        G_h=G_h,
        G=float(material.shear_modulus),
        G_c_h=G_c_h,
        G_c=float(material.energy_release_rate),
        lefm_load=lefm,
        max_stretch_ratio=_stretch_ratio(column, U, u0),
        uncracked=u0,
        cracked=uc,
        y=y,
        iterations=iterations,
    )


def _stretch_ratio(column: Model, load: float, u: np.ndarray) -> float:
    """Largest ``|eta| / (sqrt(r) rbar)`` over the bonds of the x-invariant column ``u`` at ``load``."""
    p, oy = column.pad, column.offsets[:, 1]
    padded = np.concatenate([-load * np.ones(p), u, load * np.ones(p)])
    j = np.arange(len(u))
    eta = padded[p + j[None, :] + oy[:, None]] - u[None, :]
    crit = np.asarray(column.material.critical_stretch(jnp.asarray(column.bond_length)))
    return float(np.max(np.abs(eta) / crit[:, None]))


class StripCollar(eqx.Module):
    """The strip's collar displacement ``g(t, x) = peak (1 - cos(pi min(t / ramp_time, 1))) / 2 s(x)`` (m).

    ``peak`` (m, an array: a new value needs no new compile), ``shape`` the profile ``s`` at the
    collar's nodes, ``ramp_time`` (s).
    """

    peak: jax.Array
    shape: jax.Array
    ramp_time: float = eqx.field(static=True)

    def __call__(self, t, _x):
        dtype = jnp.result_type(t, float)  # the run's dtype
        ramp = 0.5 * (1.0 - jnp.cos(jnp.pi * jnp.minimum(t / self.ramp_time, 1.0)))
        return (self.peak.astype(dtype) * ramp) * self.shape.astype(dtype)


def notched_strip(
    material,
    *,
    nodes: int = 16,
    height: float = 1.0,
    length: float = 4.0,
    notch_length: float = 1.0,
    load: float = 1.0,
    ramp_time: float = 9.5,
    quadrature: str = "partial_area",
):
    """The notched fixed-grip strip: ``(model, collar, threshold)`` for :func:`peridax.simulate`.

    A dirichlet ``length x height`` strip, ``nodes`` across the height (even), a notch along
    ``y = H/2`` from the left collar to ``x = notch_length``; ``collar(t, x)`` holds
    ``U(t) s(x)`` with ``U(t) = load U_c,h (1 - cos(pi min(t / ramp_time, 1))) / 2`` (a smooth
    ramp, then held), ``s = +1`` above, ``-1`` below, ``sign(y - H/2)`` on the left (the notch
    opened) and the uncracked equilibrium column ``u_0 / U_c,h`` of :func:`strip_threshold` on the
    right. ``threshold`` is :func:`strip_threshold` of the model. ``load`` is ``U_max / U_c,h``
    (> 0); lengths in m, ``ramp_time`` in s. The collar is a :class:`StripCollar`, whose peak is an
    array: runs at other loads, ``eqx.tree_at(lambda c: c.peak, collar, new_peak)``, reuse one compiled
    :func:`peridax.simulate`.
    """
    n = _checks.integer("nodes", nodes, minimum=8)
    for name, value in (("height", height), ("load", load), ("ramp_time", ramp_time)):
        _checks.positive(name, value)
    if not 0 < notch_length < length:
        raise ValueError(f"notch_length must be in (0, length = {length!r}), got {notch_length!r}")
    h = height / n
    grid = Grid((int(round(length / h)), n), h, "dirichlet")
    plain = Model(material, grid, quadrature)
    notch = np.array([[-(plain.pad + 1) * h, 0.5 * height], [notch_length, 0.5 * height]])
    model = Model(material, grid, quadrature, notch=notch)
    threshold = strip_threshold(plain)
    x = np.asarray(model.collar_coordinates())
    rows = np.clip(np.floor(x[..., 1] / h).astype(int), 0, n - 1)
    side = np.where(x[..., 0] < 0, np.sign(x[..., 1] - 0.5 * height), threshold["uncracked"][rows] / threshold["load"])
    shape = jnp.asarray(np.where(x[..., 1] > height, 1.0, np.where(x[..., 1] < 0, -1.0, side)))
    collar = StripCollar(jnp.asarray(load * threshold["load"]), shape, float(ramp_time))
    return model, collar, threshold
