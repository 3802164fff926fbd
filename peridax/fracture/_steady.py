r"""A steadily running crack: its speed and where the released energy goes, per unit crack advance.

For a crack running along ``x`` (a fixed-grip strip, ``docs/fracture.md``, "Crack speed
against load"):

* :func:`tip_speed_fit` fits ``a(t) = a_0 + v t`` by least squares to the tip position
  over the saves whose tip lies in ``[x_from, x_to]`` (far from both ends of the strip),
  and reports the window and the fit's RMS residual.
* :func:`energy_partition` splits the run's energy ``kinetic + stored + dissipated`` of
  one save, exactly (round-off), into four parts: the broken bonds crossing the crack set
  (``line``; stored plus dissipated energy of those bonds), the other broken bonds
  (``off_line``: process zone and damage spots), and the kinetic energy plus the strain
  energy of the intact bonds of the nodes behind the tip (``wake``, ``x < a``) and ahead
  of it (``ahead``). A bond ``(x, o)`` belongs to its node ``x``, with the weight the
  model's energy gives it.
* :func:`energy_per_advance` is the least-squares slope ``dE/da`` of each part against the
  tip position ``a`` over a window: per unit crack advance, ``line`` tends to ``G_c,h``,
  ``-ahead`` is the energy the strip releases (``G0 = 2 G_h U^2 / H`` for a strip of
  height ``H`` with faces at ``+-U``), and ``line + off_line + wake = -ahead + drift``
  where ``drift`` is the slope of the total (zero for exact dynamics at fixed grip).
* :func:`line_tip` and :func:`line_bonds`: the tip of a straight crack along ``y = line_y``
  and the bonds crossing that line (a cheap crack set for a crack whose path is known);
  :func:`steady_crack` puts the four together over the saves of a run.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..model import Model, bond_dissipation, bond_stretches, cast_floating, unit_index
from ._crackset import crack_set
from ._diagnostics import _broken, bond_critical_stretch

PARTS = ("line", "off_line", "wake", "ahead")


def tip_speed_fit(t, tip, *, x_from: float, x_to: float) -> dict:
    """Least-squares line ``a = a_0 + v t`` through the tip positions ``tip`` (m) at ``t`` (s) with ``x_from <= tip <= x_to``.

    Args:
        t: save times ``(n,)`` (s), finite, strictly increasing.
        tip: tip position along the crack ``(n,)`` (m); NaN where a save has no tip (left out).
        x_from, x_to: the window (m), finite, ``x_from < x_to``; at least 3 saves must fall in it.

    Returns ``speed`` (m/s), ``intercept`` (m), ``residual`` (RMS of ``a - a_0 - v t``, m),
    ``saves`` (indices used), ``t_window`` and ``x_window`` (first and last of them, s and m).
    """
    t, tip = np.asarray(t, dtype=np.float64), np.asarray(tip, dtype=np.float64)
    if t.ndim != 1 or tip.shape != t.shape:
        raise ValueError(f"t and tip must both have shape (n,); got t {t.shape}, tip {tip.shape}")
    _checks.finite("t", t)
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    _checks.finite("x_from", x_from)
    _checks.finite("x_to", x_to)
    if not x_from < x_to:
        raise ValueError(f"x_from must be < x_to, got x_from = {x_from!r}, x_to = {x_to!r}")
    keep = np.flatnonzero(np.isfinite(tip) & (tip >= x_from) & (tip <= x_to))
    if keep.size < 3:
        raise ValueError(
            f"the window [x_from, x_to] = [{x_from:g}, {x_to:g}] m holds {keep.size} saves with a tip; it needs >= 3"
        )
    speed, intercept = np.polyfit(t[keep], tip[keep], 1)
    residual = tip[keep] - (intercept + speed * t[keep])
    return {
        "speed": float(speed),
        "intercept": float(intercept),
        "residual": float(np.sqrt(np.mean(residual**2))),
        "saves": keep,
        "t_window": (float(t[keep[0]]), float(t[keep[-1]])),
        "x_window": (float(tip[keep[0]]), float(tip[keep[-1]])),
    }


@jax.jit
def _bond_energies(model: Model, u, v, collar, history):
    """Per-bond stored and dissipated energy ``(K, nx, ny)`` (J), the broken bonds and the per-node kinetic energy (J).

    Broken is :func:`peridax.fracture.critical_bonds`' rule (past critical now or before, or cut).
    """
    pot, w = cast_floating((model.material.potential, model.weights), u.dtype)
    s = bond_stretches(model, u, collar)
    secant = (history > 0) & (s <= history)
    stored = jnp.where(secant, pot.d1(history) * s, pot(s) - bond_dissipation(pot, history))
    factor = model.bonds.factors(u.dtype, energy=True) * model.grid.cell_area * w[:, None, None]
    inside = jnp.asarray(model.grid.mask, u.dtype)
    kinetic = 0.5 * model.material.density.astype(u.dtype) * model.grid.cell_area * inside * v * v
    eta = model.bonds.elongation(model.bonds.padded(u, collar))
    crit = bond_critical_stretch(model).astype(u.dtype)[:, None, None]
    broken = _broken(eta, crit, history, model.bonds.cut()) & model.bonds.present()
    return stored * factor, bond_dissipation(pot, history) * factor, broken, kinetic


def energy_partition(model: Model, u, v, *, collar=None, history=None, tip: float, line=None) -> dict:
    """Energies (J) of one save split into :data:`PARTS` (module doc); their sum is ``kinetic + stored + dissipated``.

    Args:
        u, v: displacement (m) and velocity (m/s) ``(nx, ny)``.
        collar: dirichlet collar displacement ``(px, py)`` (m), or ``None``.
        history: per-bond history ``(K, nx, ny)`` of an irreversible run, or ``None`` (reversible).
        tip: position (m) along ``x`` separating the wake (``x < tip``) from the field ahead, finite.
        line: bool ``(K, nx, ny)``, the broken bonds of the crack line; ``None``: those crossing
            the crack set (:attr:`CrackSet.crossing` of :func:`crack_set`).

    Also returns ``total`` (the sum of the parts).
    """
    _checks.finite("tip", tip)
    _checks.field("u", u, model.grid.shape)
    _checks.field("v", v, model.grid.shape)
    if line is None:
        line = crack_set(model, u, collar=collar, history=history).crossing
    if np.shape(line) != (len(model.offsets),) + model.grid.shape:
        raise ValueError(f"line must have shape (K, nx, ny) = {(len(model.offsets),) + model.grid.shape}, got {np.shape(line)}")
    dtype = jnp.asarray(u).dtype if jnp.issubdtype(jnp.asarray(u).dtype, jnp.floating) else jnp.float32
    kappa = jnp.zeros((len(model.offsets),) + model.grid.shape, dtype) if history is None else jnp.asarray(history, dtype)
    g = None if collar is None else jnp.asarray(collar, dtype)
    energies = _bond_energies(model, jnp.asarray(u, dtype), jnp.asarray(v, dtype), g, kappa)
    stored, lost, kinetic = (np.asarray(a, np.float64) for a in (energies[0], energies[1], energies[3]))
    broken = np.asarray(energies[2])
    line = np.asarray(line, bool) & broken
    off = broken & ~line
    intact = (stored * ~broken).sum(axis=0) + kinetic
    behind = np.asarray(model.grid.coordinates())[..., 0] < tip
    parts = {
        "line": float((stored + lost)[line].sum()),
        "off_line": float((stored + lost)[off].sum()),
        "wake": float(intact[behind].sum()),
        "ahead": float(intact[~behind].sum()),
    }
    return {**parts, "total": sum(parts.values())}


def line_tip(model: Model, u, *, line_y: float) -> float:
    """Tip (m) of a straight crack along ``y = line_y`` from the left edge: end of the run of open faces across the line.

    A face between the node rows on either side of the line is open when the jump across it
    passes the critical stretch of the stencil's longest bond, or when the model's notch cuts
    it (the crack set's rule, module doc of :mod:`peridax.fracture._crackset`). Closed gaps shorter than ``eps`` behind the
    tip are bridged (a face of the wake falling shut for a moment); the tip is the left end
    ``k h`` of the first longer run of closed faces (``nx h`` when there is none). The faces
    lie inside ``D``, so the rule needs no collar displacement.
    """
    _checks.field("u", u, model.grid.shape)
    j = _line_row(model, line_y)
    u = np.asarray(u, np.float64)
    crit = float(np.max(np.asarray(bond_critical_stretch(model))))
    closed = np.abs(u[:, j] - u[:, j - 1]) <= crit
    cut = model.bonds.cut()
    if cut is not None:
        closed &= ~np.asarray(cut[unit_index(model.offsets, (0, 1)), :, j - 1])
    gap = max(1, int(np.ceil(float(model.material.horizon) / model.grid.spacing)))
    run = np.convolve(closed.astype(int), np.ones(gap, int), mode="full")[gap - 1 :]  # closed faces in [k, k + gap)
    starts = np.flatnonzero(run[: len(closed)] >= min(gap, len(closed)))
    return (int(starts[0]) if starts.size else len(closed)) * model.grid.spacing


def _line_row(model: Model, line_y: float) -> int:
    """Index ``j`` of the first node row above ``y = line_y`` (the line runs between rows ``j - 1`` and ``j``)."""
    _checks.finite("line_y", line_y)
    h, ny = model.grid.spacing, model.grid.shape[1]
    j = int(round(line_y / h))
    if not (1 <= j < ny and abs(j * h - line_y) < 1e-6 * h):
        raise ValueError(
            f"line_y must lie between two node rows inside the grid (a multiple of h = {h:g} in (0, {ny * h:g})), got {line_y!r}"
        )
    return j


def line_bonds(model: Model, *, line_y: float):
    """Bonds ``(K, nx, ny)`` whose segment crosses ``y = line_y``, and the ``x`` (m) where it does (``inf`` elsewhere)."""
    _line_row(model, line_y)
    x = np.asarray(model.grid.coordinates(), np.float64)
    o = model.offsets.astype(np.float64)[:, None, None, :] * model.grid.spacing
    y0, y1 = x[None, ..., 1], x[None, ..., 1] + o[..., 1]
    crosses = (y0 - line_y) * (y1 - line_y) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        where = x[None, ..., 0] + o[..., 0] * (line_y - y0) / o[..., 1]
    return crosses, np.where(crosses, where, np.inf)


def energy_per_advance(tip, parts: dict, saves) -> dict:
    """Slopes ``dE/da`` (J/m) of each part against the tip position over ``saves`` (least squares), and ``drift``.

    Args:
        tip: tip positions ``(n,)`` (m).
        parts: ``{name: (n,) energies}`` with the :data:`PARTS` (J), e.g. from :func:`energy_partition` per save.
        saves: indices of the window (>= 3 saves with distinct tip positions).

    Returns ``line``, ``off_line``, ``wake``, ``released`` (``-d ahead / da``), ``drift``
    (slope of the total) and ``sum`` (``line + off_line + wake``, equal to ``released + drift``).
    """
    missing = [p for p in PARTS if p not in parts]
    if missing:
        raise ValueError(f"parts must hold {PARTS}; missing {missing}")
    saves = np.asarray(saves, dtype=int)
    a = np.asarray(tip, dtype=np.float64)[saves]
    if saves.size < 3 or np.ptp(a) <= 0:
        raise ValueError(
            f"saves must select >= 3 saves over which the tip moves; got {saves.size} spanning {np.ptp(a) if a.size else 0:g} m"
        )

    def slope(name):
        return float(np.polyfit(a, np.asarray(parts[name], dtype=np.float64)[saves], 1)[0])

    out = {name: slope(name) for name in PARTS[:3]}
    out["released"] = -slope("ahead")
    out["drift"] = sum(slope(p) for p in PARTS)
    out["sum"] = out["line"] + out["off_line"] + out["wake"]
    return out


def steady_crack(model: Model, solution, *, history, collar=None, line_y: float, x_from: float, x_to: float) -> dict:
    """Speed and energy per unit advance of a straight crack running along ``y = line_y`` in a run (module doc).

    Args:
        model: the run's model.
        solution: the run's :class:`peridax.Solution` with ``u``, ``v`` and ``t`` saved.
        history: per-bond history at every save ``(n, K, nx, ny)`` (irreversible runs, e.g.
            the ``history`` of each chunk of :func:`peridax.integrate.simulate_chunks`), or ``None``.
        collar: the scene's ``boundary_displacement`` ``g(t, x)``, or ``None``.
        line_y: the crack line (m), between two node rows.
        x_from, x_to: the window of tip positions (m), as for :func:`tip_speed_fit`.

    The tip is :func:`line_tip`; the crack line's bonds are the broken bonds crossing
    ``y = line_y`` behind the tip (:func:`line_bonds`). Returns ``t``, ``tip`` (m), ``fit``
    (of :func:`tip_speed_fit`), ``parts`` (energies of the window's saves ``fit["saves"]``, J)
    and ``per_advance`` (J/m, :func:`energy_per_advance`).
    """
    if solution.u is None or solution.v is None:
        raise ValueError("solution must have saved u and v (save='state' or 'uv')")
    t = np.asarray(solution.t, dtype=np.float64)
    if history is not None and np.shape(history)[:2] != (len(t), len(model.offsets)):
        raise ValueError(
            f"history must have shape (n, K, nx, ny) = ({len(t)}, {len(model.offsets)}, ...), got {np.shape(history)}"
        )
    crosses, where = line_bonds(model, line_y=line_y)
    xc = model.collar_coordinates()
    gs = [None if collar is None else collar(jnp.asarray(ti, solution.u.dtype), xc) for ti in t]
    tip = np.array([line_tip(model, solution.u[i], line_y=line_y) for i in range(len(t))])
    fit = tip_speed_fit(t, tip, x_from=x_from, x_to=x_to)
    rows = [
        energy_partition(
            model,
            solution.u[i],
            solution.v[i],
            collar=gs[i],
            history=None if history is None else history[i],
            tip=tip[i],
            line=crosses & (where < tip[i]),
        )
        for i in fit["saves"]
    ]
    parts = {p: np.array([row[p] for row in rows]) for p in (*PARTS, "total")}
    per_advance = energy_per_advance(tip[fit["saves"]], parts, np.arange(len(rows)))
    return {"t": t, "tip": tip, "fit": fit, "parts": parts, "per_advance": per_advance}
