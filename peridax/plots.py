r"""Figures of a run (matplotlib ``Figure`` objects saved with Agg, whatever backend the session chose).

The damage frames and the crack length come from the per-save diagnostics
(:mod:`peridax.fracture._saves`): :func:`peridax.damage` (the weighted fraction of critically
stretched bonds, docs/physics.md §3) and :func:`peridax.crack_length` (a Cauchy-Crofton
count of broken bonds over the stencil's directions).

The figures are :class:`matplotlib.figure.Figure` objects made without pyplot: saving one to PNG
draws it with Agg whatever backend is selected, and importing this module selects none, so that a
notebook's ``plt.show()`` keeps its own backend and the command line writes figures without a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from jaxtyping import Array
from matplotlib.figure import Figure

from . import io
from ._units import unit
from .fracture import CrackSet, crack_set, damage_field
from .integrate import Solution
from .model import Model


def draw(
    results: str | Path,
    model: Model,
    collars: list[Array | None] | None = None,
    times: list[float] | None = None,
    crack: CrackSet | None = None,
) -> list[Path]:
    """Draw ``fields.png``, ``crack.png``, ``energy.png``, ``residual.png`` next to ``results`` (a results.h5).

    ``crack``: the crack set of the last save (default: computed from it, without an irreversible run's earlier saves).
    """
    results = Path(results)
    sol, info = io.load(results), io.read_info(results)
    t = np.asarray(sol.t)
    picks = _pick_saves(t, times)
    collars = collars or [None] * len(t)
    assert sol.u is not None  # a results file holds u, v and the energies
    damage = info.fields.get("damage")
    if damage is None:
        damage = np.stack([np.asarray(damage_field(model, sol.u[i], collars[i])) for i in range(len(t))])
    extent = [0, model.grid.extent[0], 0, model.grid.extent[1]]
    out = results.parent
    if crack is None:
        crack = crack_set(model, np.asarray(sol.u[-1]), collar=None if collars[-1] is None else np.asarray(collars[-1]))
    track = io.read_crack(results)
    paths = [
        io.save_figure(_fields_figure(np.asarray(sol.u), damage, t, picks, extent), out / "fields.png"),
        io.save_figure(_crack_figure(model, crack, track, t, info.diagnostics.get("crack_length"), extent), out / "crack.png"),
        io.save_figure(_energy_figure(sol), out / "energy.png"),
        io.save_figure(_residual_figure(sol), out / "residual.png"),
    ]
    return paths


def _pick_saves(t: np.ndarray, times: list[float] | None) -> list[int]:
    if times:
        return sorted({int(np.argmin(np.abs(t - s))) for s in times})
    return sorted({int(round(i)) for i in np.linspace(0, len(t) - 1, min(4, len(t)))})


def _fields_figure(u, damage, t, picks, extent):
    """Snapshots of u and the damage; each u frame on its own symmetric scale (:func:`frame_scale`) and colour bar."""
    fig = Figure(figsize=(3.6 * len(picks), 6.4), layout="constrained")
    axes = fig.subplots(2, len(picks), squeeze=False)
    for j, i in enumerate(picks):
        lim = frame_scale(u[i])
        a = axes[0, j].imshow(u[i].T, origin="lower", extent=extent, cmap="RdBu_r", vmin=-lim, vmax=lim)
        axes[0, j].set_title(f"u at t = {t[i]:.3g} s")
        fig.colorbar(a, ax=axes[0, j], label=f"u ({unit('u')}), +-{lim:.3g}", shrink=0.8)
        b = axes[1, j].imshow(damage[i].T, origin="lower", extent=extent, cmap="inferno", vmin=0, vmax=1)
        axes[1, j].set_title(f"damage at t = {t[i]:.3g} s")
    fig.colorbar(b, ax=axes[1, :], label="damage P", shrink=0.8)
    fig.suptitle(f"u: each frame's colours span +-(the {SCALE_PERCENTILE:g}th percentile of its |u|); damage: 0 to 1")
    return fig


SCALE_PERCENTILE = 99.0


def frame_scale(u) -> float:
    """Colour limit of one displacement frame: ``lim = percentile_99(|u|)`` (a node's own value), else ``max |u|``, else 1.

    Robust (the 1% largest nodes, a few flown off, saturate instead of setting the scale) and the
    frame's own, so a later frame that flies off cannot blank an earlier one. ``max |u|`` when fewer
    than 1% of the nodes move; 1 when none does. Units of ``u`` (m); non-finite values are left out.
    """
    a = np.abs(np.asarray(u, dtype=float))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 1.0
    return float(np.percentile(a, SCALE_PERCENTILE, method="higher")) or float(a.max()) or 1.0


def _crack_figure(model: Model, crack: CrackSet, track: dict, t, broken_length, extent):
    """The crack set's faces (pre-crack included), the process zone shaded, the tips marked; length against time."""
    from matplotlib.collections import LineCollection

    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax0, ax1 = fig.subplots(1, 2)
    zone = np.where(crack.process_zone, 1.0, np.nan)
    ax0.imshow(zone.T, origin="lower", extent=extent, cmap="autumn", alpha=0.35, vmin=0, vmax=1)
    ax0.add_collection(LineCollection(list(crack.segments()), colors="k", linewidths=1.2, label="crack set"))
    if len(crack.tips):
        ax0.plot(*crack.tips.T, "rx", ms=8, mew=2, label="tips")
    ax0.set(xlim=extent[:2], ylim=extent[2:], aspect="equal", title=f"crack set at t = {t[-1]:.3g} s (process zone shaded)")
    ax0.legend(loc="upper right", fontsize="small")
    if track:
        ax1.plot(track["t"], track["length"], "k-", label="crack set length")
    if broken_length is not None:
        ax1.plot(t, broken_length, "k--", alpha=0.5, label="all broken bonds (crack_length)")
    _label(ax1, "crack length (m)")
    return fig


def _energy_figure(sol: Solution):
    t = np.asarray(sol.t)
    assert sol.work is not None and sol.collar_work is not None and sol.load_work is not None  # a results file holds the energies
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.subplots()
    for name, series in [
        ("kinetic", sol.kinetic),
        ("strain PD_h", sol.potential),
        ("load potential -int b u", -sol.work),
        ("total E", sol.total_energy),
        ("E(0) + work in (collar, loads)", sol.total_energy[0] + sol.collar_work - sol.load_work),
    ]:
        ax.plot(t, np.asarray(series), "--" if name.startswith("E(0)") else "-", label=name)
    _label(ax, "energy (J per unit thickness)")
    return fig


def _residual_figure(sol: Solution):
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(np.asarray(sol.t), np.asarray(sol.energy_residual), "k-")
    _label(ax, "energy residual / energy put in (Solution.energy_scale)", legend=False)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    return fig


def _label(ax, ylabel: str, legend: bool = True) -> None:
    """Time on x, ``ylabel`` on y, a light grid (and the legend)."""
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    if legend:
        ax.legend()
    ax.grid(alpha=0.3)
