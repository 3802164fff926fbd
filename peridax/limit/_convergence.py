r"""Measured convergence to the small-horizon limit on the periodic square (docs/physics.md §4, §5).

The error of a run at time ``t`` is ``||u_eps(t) - u_ref(t)||_L2 / ||u_ref(t) - u_static||_L2``
over the nodes farther than ``band * eps`` from the crack (all nodes without one),
with ``u_ref`` an exact solution:

* ``data="mode"``: ``u0 = A sin(k_x x) sin(k_y y)``, ``v0 = 0``; the local limit is
  ``cos(c_s |k| t) u0``; at fixed ``eps`` (``spacings=``) the reference is the continuum
  peridynamic mode ``cos(w(|k|) t) u0`` (``material.dispersion``), the limit of ``h -> 0``.
* ``data="precrack"``: two straight cracks across the square at ``y = L/4`` and ``3L/4``,
  held open by a jump ``jump`` (far past the critical stretch, so bonds across them
  carry no force: traction-free faces), plus a small mode ``A s(y) sin(k_x x) sin(2 pi y / L)``
  with ``s = +1`` between the cracks and ``-1`` outside, which is an exact standing
  mode of the cracked local body (zero normal derivative on the faces).

At fixed ``m`` a quadrature whose ``G_h != G`` converges to the mode with the
wrong frequency ``sqrt(G_h / G) c_s |k|``: its predicted plateau is
``|cos(sqrt(G_h / G) w t) - cos(w t)| / |cos(w t)|``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..batch import run_stacked, stable_steps, stack_models
from ..model import Grid, Material, Model
from ._local import standing_wave, wave_vector

DATA = ("mode", "precrack")


class ConvergenceStudy(NamedTuple):
    """Errors of a family of runs against an exact limit, and their fitted log-log rates."""

    horizon: np.ndarray  # (n,) eps in m
    spacing: np.ndarray  # (n,) h in m
    time: np.ndarray  # (T,) s
    quadratures: tuple[str, ...]
    error: np.ndarray  # (Q, n, T) relative L2 errors
    rate: np.ndarray  # (Q, T) slope of log error against log eps (or log h at fixed eps)
    modulus_ratio: np.ndarray  # (Q, n) G_h / G
    plateau: np.ndarray  # (Q, T) predicted eps -> 0 error at fixed m from G_h / G (nan at fixed eps)


def convergence_study(
    material: Material,
    horizons: float | Sequence[float],
    *,
    time: float,
    saves: int = 1,
    ratio: float = 3.0,
    spacings: Sequence[float] | None = None,
    data: str = "mode",
    mode: tuple[int, int] = (1, 1),
    amplitude: float = 1e-6,
    jump: float | None = None,
    quadratures: Sequence[str] = ("partial_area", "partial_area_compatible"),
    courant: float = 0.5,
    side: float = 1.0,
    band: float = 1.0,
) -> ConvergenceStudy:
    """Errors at times ``time * j / saves`` (``j = 1..saves``) of runs on the periodic square of ``side`` (m).

    Args:
        material: potential, influence and density (its horizon is replaced).
        horizons: the ``eps`` (m) of the runs, with ``h = eps / ratio``; or one ``eps`` with ``spacings``.
        spacings: the ``h`` (m) of a study at fixed ``eps`` (``data="mode"`` only).
        data: ``"mode"`` or ``"precrack"`` (see the module doc); ``mode = (k1, k2)`` its wave numbers.
        amplitude: mode amplitude (m), small enough for the linear regime.
        jump: crack opening (m) for ``"precrack"`` (default ``50 sqrt(eps_max) rbar``).
        quadratures: rules compared in one batch per base rule (e.g. plain and ``_compatible``).
        courant: ``dt`` as a fraction of the stable step of the coarsest run, scaled with ``h``
            for the finer ones (at fixed ``eps`` the stable step hardly shrinks with ``h``, so a
            ``dt`` at the stability limit would leave a temporal error floor).
        band: half-width of the excluded crack band, in units of ``eps``.
    """
    _checks.choice("data", data, DATA)
    _checks.integer("saves", saves, minimum=1)
    _checks.positive("time", time)
    _checks.positive("courant", courant)
    if not courant <= 1:
        raise ValueError(f"courant must be in (0, 1], got {courant}")
    eps, h, fixed_eps = _family(horizons, spacings, ratio)
    if fixed_eps and data == "precrack":
        raise ValueError("a study at fixed eps (spacings=) needs data='mode': the cracked nonlocal body has no exact mode")
    quadratures = tuple(quadratures)
    times = time * np.arange(1, saves + 1) / saves
    error = np.zeros((len(quadratures), len(eps), saves))
    ratios = np.zeros((len(quadratures), len(eps)))
    per_spacing = math.inf  # dt / h of the coarsest run: time is refined with space in both families
    for r in np.argsort(-np.asarray(h), kind="stable"):
        e, hh = eps[r], h[r]
        n = int(round(side / hh))
        if abs(n * hh - side) > 1e-9 * side:
            raise ValueError(f"side / spacing must be an integer; got {side:g} / {hh:g} = {side / hh:g}")
        mat = eqx.tree_at(lambda m: m.horizon, material, jnp.asarray(e))
        grid = Grid((n, n), hh, "periodic")
        u0, reference, region = _data(
            data, grid, mat, mode, amplitude, jump or 50 * math.sqrt(max(eps)) * float(mat.potential.rbar), band, fixed_eps
        )
        models = [Model(mat, grid, q) for q in quadratures]
        ratios[:, r] = [float(m.shear_modulus / mat.shear_modulus) for m in models]
        u, dt = _run(models, u0, time, saves, courant, per_spacing * hh)
        per_spacing = min(per_spacing, dt / hh)
        ref = np.stack([reference(t) for t in times])
        static = reference(None)
        for q in range(len(quadratures)):
            diff = (u[q][1:] - ref)[:, region]
            error[q, r] = np.linalg.norm(diff, axis=1) / np.linalg.norm((ref - static)[:, region], axis=1)
    x = h if fixed_eps else eps
    rate = np.array(
        [
            [np.polyfit(np.log(x), np.log(error[q, :, j]), 1)[0] if len(x) > 1 else np.nan for j in range(saves)]
            for q in range(len(quadratures))
        ]
    )
    w = float(material.wave_speed) * _frequency_factor(data, mode, side)
    plateau = np.full((len(quadratures), saves), np.nan)
    if not fixed_eps:
        c = np.cos(w * times)
        plateau = np.abs(np.cos(np.sqrt(ratios[:, -1:]) * w * times) - c) / np.abs(c)
    return ConvergenceStudy(np.asarray(eps), np.asarray(h), times, quadratures, error, rate, ratios, plateau)


def _family(horizons, spacings, ratio):
    if spacings is None:
        eps = [float(e) for e in np.atleast_1d(horizons)]
        if not eps:
            raise ValueError("horizons must hold at least one horizon")
        _checks.positive("ratio", ratio)
        for e in eps:
            _checks.positive("horizons", e)
        return eps, [e / ratio for e in eps], False
    if np.ndim(horizons) != 0:
        raise ValueError("with spacings=, horizons must be one horizon (m)")
    h = [float(s) for s in np.atleast_1d(spacings)]
    if not h:
        raise ValueError("spacings must hold at least one spacing")
    for s in h:
        _checks.positive("spacings", s)
    return [float(horizons)] * len(h), h, True


def _frequency_factor(data, mode, side):
    """``|k|`` of the mode (rad/m)."""
    ky = 2 * math.pi * (1 if data == "precrack" else mode[1]) / side
    return math.hypot(2 * math.pi * mode[0] / side, ky)


def _data(data, grid: Grid, mat: Material, mode, amplitude, jump, band, fixed_eps):
    """Initial displacement, ``reference(t)`` (``t=None``: its static part) and the measured region."""
    side = grid.extent[0]
    if data == "mode":
        phi = np.asarray(standing_wave(grid, mode, amplitude))
        k = float(jnp.linalg.norm(wave_vector(grid, mode)))
        w = float(mat.dispersion(k)) if fixed_eps else float(mat.wave_speed) * k
        return phi, lambda t: 0.0 * phi if t is None else math.cos(w * t) * phi, np.ones(grid.shape, bool)
    x = np.asarray(grid.coordinates())
    y = x[..., 1] / side
    inner = (y > 0.25) & (y < 0.75)
    fx = np.sin(2 * math.pi * mode[0] * x[..., 0] / side) if mode[0] else np.ones(grid.shape)
    phi = amplitude * np.where(inner, 1.0, -1.0) * fx * np.sin(2 * math.pi * y)
    static = jump * inner
    w = float(mat.wave_speed) * _frequency_factor(data, mode, side)
    dist = np.minimum(np.abs(y - 0.25), np.abs(y - 0.75)) * side
    region = dist > band * float(mat.horizon)
    if not region.any():
        raise ValueError(
            f"band = {band:g} horizons leaves no node to measure at eps = {float(mat.horizon):g}; use a smaller band"
        )
    return static + phi, lambda t: static if t is None else static + math.cos(w * t) * phi, region


def _run(models: list[Model], u0, time, saves, courant, dt_max) -> tuple[list[np.ndarray], float]:
    """``u`` at the saves of each model (the quadratures of one base rule batched together), and ``dt``."""
    bases = [m.quadrature.removesuffix("_compatible") for m in models]
    # the quadratures of one base rule differ only by the factor G_h / G_h(raw areas): stack them on the plain model
    plain = {base: Model(models[bases.index(base)].material, models[0].grid, base) for base in dict.fromkeys(bases)}
    stacks = {
        base: stack_models(
            [
                eqx.tree_at(lambda m: m.area, p, p.area * (models[i].shear_modulus / p.shear_modulus))
                for i, b in enumerate(bases)
                if b == base
            ]
        )
        for base, p in plain.items()
    }
    stable = min(float(np.min(stable_steps(st))) for st in stacks.values())
    sub = int(math.ceil(time / saves / min(courant * stable, dt_max)))
    u0 = jnp.asarray(u0)
    out: dict[int, np.ndarray] = {}
    for base, stacked in stacks.items():
        group = [i for i, b in enumerate(bases) if b == base]
        res = run_stacked(stacked, len(group), u0, jnp.zeros_like(u0), dt=time / (saves * sub), steps=saves * sub, save_every=sub)
        for b, i in enumerate(group):
            out[i] = np.asarray(res.saved[b])
    return [out[i] for i in range(len(models))], time / (saves * sub)
