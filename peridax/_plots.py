r"""Figures of a run (matplotlib, headless Agg) and the provisional fracture diagnostics they draw.

PROVISIONAL: :func:`provisional_damage` and :func:`provisional_crack_length`
stand in for ``pdx.damage`` and ``pdx.crack_length`` until the fracture module
lands; the lead replaces the two entries of :data:`DIAGNOSTICS` (and the two
functions) with them.

* damage (PHYSICS.md §3): the weighted fraction of critically stretched bonds,
  ``P_i = sum_o w_o r_o chi(|eta_io| > sqrt(r_o) rbar) / sum_o w_o r_o``;
* crack length: the opened bonds' weight over what a unit length of a straight
  crack along ``x`` opens, ``L = h^2 sum_{i in D} sum_o w_o chi2_io / (sum_o w_o |o_y| h)``
  with ``chi2`` for bonds past twice their critical stretch (exact for a straight,
  opened crack along a grid axis; the factor 2 leaves out the near-critical bonds
  of the process zone at a running tip, which would count as crack).
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import matplotlib
import numpy as np
from jaxtyping import Array

from . import io
from ._integrate import Solution
from ._model import Model

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the headless backend)


def _broken_bonds(model: Model, u: Array, collar: Array | None, factor: float = 1.0):
    """Per offset: ``(w_o, r_o, chi(|eta_io| > factor sqrt(r_o) rbar) * exists_io, exists_io)`` over the grid's nodes."""
    U = model._padded(u, collar)
    centre = model._shifted(U, (0, 0))
    rbar = model.material.potential.rbar.astype(u.dtype)
    w = model.weights.astype(u.dtype)
    for k, (o, r) in enumerate(zip(model.offsets, model.bond_length)):
        eta = model._shifted(U, o) - centre
        exists = 1.0 if model._exists is None else model._mask(model._exists, o, u.dtype)
        yield w[k], float(r), (jnp.abs(eta) > factor * jnp.sqrt(r) * rbar) * exists, exists


@eqx.filter_jit
def provisional_damage(model: Model, u: Array, collar: Array | None = None) -> Array:
    """PROVISIONAL stand-in for ``pdx.damage``: weighted fraction of critically stretched bonds, in [0, 1]."""
    num = den = jnp.zeros(u.shape, u.dtype)
    for w, r, broken, exists in _broken_bonds(model, u, collar):
        num, den = num + w * r * broken, den + w * r * exists
    return jnp.where(jnp.asarray(model.grid.mask), num / jnp.maximum(den, 1e-30), 0.0)


@eqx.filter_jit
def provisional_crack_length(model: Model, u: Array, collar: Array | None = None) -> Array:
    """PROVISIONAL stand-in for ``pdx.crack_length``: broken-bond weight per unit length of a straight crack (m)."""
    h = model.grid.spacing
    total = jnp.zeros(u.shape, u.dtype)
    for w, _, broken, _ in _broken_bonds(model, u, collar, factor=2.0):
        total = total + w * broken
    total = jnp.where(jnp.asarray(model.grid.mask), total, 0.0)
    per_length = jnp.sum(model.weights * jnp.abs(jnp.asarray(model.offsets[:, 1])) * h)
    return h**2 * jnp.sum(total) / per_length.astype(u.dtype)


def max_damage(model: Model, u: Array, collar: Array | None = None) -> Array:
    return jnp.max(provisional_damage(model, u, collar))


# name -> f(model, u, collar): fields (nx, ny) go to /fields, scalars to /diagnostics
DIAGNOSTICS = {"damage": provisional_damage, "crack_length": provisional_crack_length, "max_damage": max_damage}


def draw(results: str | Path, model: Model, collars: list[Array | None] | None = None, times: list[float] | None = None) -> list[Path]:
    """Draw ``fields.png``, ``crack.png``, ``energy.png``, ``residual.png`` next to ``results`` (a results.h5)."""
    results = Path(results)
    sol, info = io.load(results), io.read_info(results)
    t = np.asarray(sol.t)
    picks = _pick_saves(t, times)
    collars = collars or [None] * len(t)
    damage = info.fields.get("damage")
    if damage is None:
        damage = np.stack([np.asarray(provisional_damage(model, sol.u[i], collars[i])) for i in range(len(t))])
    extent = [0, model.grid.extent[0], 0, model.grid.extent[1]]
    out = results.parent
    paths = [
        io.save_figure(_fields_figure(np.asarray(sol.u), damage, t, picks, extent), out / "fields.png"),
        io.save_figure(_crack_figure(damage, t, info.diagnostics.get("crack_length"), extent), out / "crack.png"),
        io.save_figure(_energy_figure(sol), out / "energy.png"),
        io.save_figure(_residual_figure(sol), out / "residual.png"),
    ]
    plt.close("all")
    return paths


def _pick_saves(t: np.ndarray, times: list[float] | None) -> list[int]:
    if times:
        return sorted({int(np.argmin(np.abs(t - s))) for s in times})
    return sorted({int(round(i)) for i in np.linspace(0, len(t) - 1, min(4, len(t)))})


def _fields_figure(u, damage, t, picks, extent):
    fig, axes = plt.subplots(2, len(picks), figsize=(3.2 * len(picks), 6.2), squeeze=False, constrained_layout=True)
    lim = float(np.max(np.abs(u[picks]))) or 1.0
    for j, i in enumerate(picks):
        a = axes[0, j].imshow(u[i].T, origin="lower", extent=extent, cmap="RdBu_r", vmin=-lim, vmax=lim)
        axes[0, j].set_title(f"u at t = {t[i]:.3g} s")
        b = axes[1, j].imshow(damage[i].T, origin="lower", extent=extent, cmap="inferno", vmin=0, vmax=1)
        axes[1, j].set_title(f"damage at t = {t[i]:.3g} s")
    fig.colorbar(a, ax=axes[0, :], label="displacement u (m)", shrink=0.8)
    fig.colorbar(b, ax=axes[1, :], label="damage P (provisional)", shrink=0.8)
    return fig


def _crack_figure(damage, t, length, extent):
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    first_broken = np.where((damage > 0.5).any(axis=0), np.argmax(damage > 0.5, axis=0), -1).astype(float)
    first_broken = np.where(first_broken >= 0, t[first_broken.astype(int).clip(0)], np.nan)
    im = ax0.imshow(first_broken.T, origin="lower", extent=extent, cmap="viridis", vmin=t[0], vmax=t[-1])
    ax0.set_title("crack path: time a node's damage passed 1/2")
    fig.colorbar(im, ax=ax0, label="t (s)")
    if length is not None:
        ax1.plot(t, length, "k-")
        ax1.set_ylabel("crack length (m, provisional)")
    else:
        ax1.plot(t, (damage > 0.5).sum(axis=(1, 2)), "k-")
        ax1.set_ylabel("nodes with damage > 1/2")
    ax1.set_xlabel("t (s)")
    ax1.grid(alpha=0.3)
    return fig


def _energy_figure(sol: Solution):
    t = np.asarray(sol.t)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for name, series in [("kinetic", sol.kinetic), ("strain PD_h", sol.potential), ("load potential -int b u", -sol.work),
                         ("total E", sol.total_energy), ("E(0) + work in (collar, loads)", sol.total_energy[0] + sol.collar_work - sol.load_work)]:
        ax.plot(t, np.asarray(series), "--" if name.startswith("E(0)") else "-", label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy (J per unit thickness)")
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def _residual_figure(sol: Solution):
    fig, ax = plt.subplots(figsize=(6.4, 3.6), constrained_layout=True)
    ax.plot(np.asarray(sol.t), np.asarray(sol.energy_residual), "k-")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy-balance residual (relative)")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    ax.grid(alpha=0.3)
    return fig
