r"""Fracture scenes built as :class:`peridax.scene.Scene` data, and the measurements made on their runs.

Each builder takes plain parameters, makes the scene (the same data a TOML scene file
holds: :func:`edge_crack_scene`, :func:`nucleation_scene`) and returns
``(model, u0, v0, run)`` with ``run`` the keyword arguments of :func:`peridax.simulate`, so
``simulate(model, u0, v0, **run)`` runs the scene. Units are scaled: ``G = 1`` Pa,
``rho = 1`` kg/m^3 (so ``c_s = 1`` m/s), height ``H = 1`` m; the material comes from the
``[calibration]`` closed form (``docs/physics.md`` §2): exponential potential, linear ``J``.

* :func:`mode_iii_edge_crack`: a ``W x H`` plate, an edge notch along ``y = H/2`` from the
  left edge, collar displacements ``+U(t)`` above and ``-U(t)`` below (on the faces
  parallel to the crack), ``U`` ramped to ``load`` times the LEFM threshold (discrete constants)
  ``U_c = sqrt(G_c,h H / (2 G_h))`` of a strip (release rate ``2 G U^2 / H``). The collar
  on the left continues the notch (``U sign(y - H/2)``), on the right the uncracked
  shear (``U (2y/H - 1)``).
* :func:`nucleation_plate`: the same plate without a notch, sheared through its collar,
  with a clamped circular hole (a rigid inclusion, a void of the mask: collar held at 0);
  the inclusion doubles the shear at its top and bottom, where a crack along ``x`` should appear.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .. import _checks
from ..fracture import critical_count, damage, nucleation
from ..model import Model
from ..scene import Scene
from ..scene import grid as scene_grid
from ..scene import material as scene_material


def griffith_displacement(model: Model, height: float = 1.0) -> float:
    """``U_c = sqrt(G_c,h H / (2 G_h))``: face displacement at which a strip's release rate ``2 G U^2 / H`` reaches ``G_c``."""
    return math.sqrt(float(model.energy_release_rate) * height / (2.0 * float(model.shear_modulus)))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Plate:
    """The plate both scenes stand on: ``W x 1`` m, dirichlet, ``resolution`` nodes across, scaled calibrated material.

    Attributes:
        resolution: nodes across the height ``H = 1``, >= 8 (``h = 1 / resolution``).
        duration: simulated time (s), > 0.
        saves: number of saved states after the initial one.
        width: plate width ``W`` (m), > 0.
        horizon_ratio: ``m = eps / h`` (>= 1).
        energy_release_rate: ``G_c`` in J/m^2 (> 0).
        courant: ``dt`` at most this fraction of ``model.stable_time_step()``, in ``(0, 1]``.
    """

    resolution: int
    duration: float
    saves: int
    width: float = 2.0
    horizon_ratio: float = 3.0
    energy_release_rate: float = 0.01
    courant: float = 0.8

    def __post_init__(self) -> None:
        _checks.integer("resolution", self.resolution, minimum=8)
        for name in ("width", "duration"):
            _checks.positive(name, getattr(self, name))
        if not 0 < self.courant <= 1:
            raise ValueError(f"courant must be in (0, 1], got {self.courant!r}")

    def data(self, name: str) -> dict:
        """Scene data of the plate (calibration, grid, time, outputs), for the scene ``name``."""
        h = 1.0 / self.resolution
        nx = int(round(self.width / h))
        return {
            "name": name,
            "calibration": {
                "shear_modulus": 1.0,
                "wave_speed": 1.0,
                "energy_release_rate": self.energy_release_rate,
                "horizon": self.horizon_ratio * h,
                "potential": "exponential",
                "influence": "linear",
                "model": "continuum",  # the plates' measured figures (docs/fracture.md) are of the continuum fit
            },
            "grid": {"shape": [nx, self.resolution], "size": [nx * h, 1.0], "boundary": "dirichlet"},
            "time": {"dt_fraction": self.courant, "duration": self.duration, "fit": "dt"},
            "outputs": {"saves": self.saves, "figures": False},
        }


def edge_crack_scene(
    *, notch_length: float = 0.5, load: float = 1.4, ramp_time: float = 1.0, irreversible: bool = False, **plate: Any
) -> Scene:
    """The :class:`Scene` of :func:`mode_iii_edge_crack` (same arguments).

    ``plate``: the :class:`Plate` keywords; here ``resolution = 32``, ``duration = 3.0`` and ``saves = 30`` by default.
    """
    p = Plate(**{"resolution": 32, "duration": 3.0, "saves": 30, **plate})
    n = p.resolution
    if n % 2:
        raise ValueError(f"resolution must be even (the crack line runs between node rows), got {n}")
    for name, value in (("load", load), ("ramp_time", ramp_time)):
        _checks.positive(name, value)
    if not 0 < notch_length < p.width:
        raise ValueError(f"notch_length must be in (0, width = {p.width:g}), got {notch_length!r}")
    data = p.data("mode_iii_edge_crack")
    data["notch"], data["irreversible"] = [[[-1.0 / n, 0.5], [notch_length, 0.5]]], bool(irreversible)
    unloaded = Scene.from_dict(data, "mode_iii_edge_crack")
    stencil = Model(scene_material(unloaded.data), scene_grid(unloaded.data))  # G_h, G_c,h: the stencil's, not the notch's
    data["loading"] = {
        "collar": {"amplitude": load * griffith_displacement(stencil), "start": 0.0, "ramp": ramp_time, "faces": "y"}
    }
    return Scene.from_dict(data, "mode_iii_edge_crack")


def mode_iii_edge_crack(**kwargs):
    """Mode III edge crack: returns ``(model, u0, v0, run)`` (see the module doc).

    Args:
        resolution: nodes across the height ``H = 1`` (even, so the crack line ``y = H/2``
            runs between node rows), >= 8.
        width: plate width ``W`` (m), > ``notch_length``.
        notch_length: length of the edge notch (m), in ``(0, W)``.
        load: ``U_max / U_c`` (> 0); ``U(t) = U_max min(t / ramp_time, 1)``.
        ramp_time, duration: s, > 0.
        horizon_ratio: ``m = eps / h`` (>= 1).
        energy_release_rate: ``G_c`` in J/m^2 (> 0).
        saves: number of saved states after the initial one.
        courant: ``dt`` at most this fraction of ``model.stable_time_step()``, in ``(0, 1]``.
        irreversible: carry the bond history (see :func:`peridax.simulate`).
    """
    return _run_of(edge_crack_scene(**kwargs))


def nucleation_scene(*, inclusion_radius: float = 0.15, load_rate: float = 0.01, **plate: Any) -> Scene:
    """The :class:`Scene` of :func:`nucleation_plate`: ``inclusion_radius`` (m, in ``(0, 0.25 H)``), ``load_rate`` (m/s, > 0).

    ``plate``: the :class:`Plate` keywords; here ``resolution = 24``, ``duration = 14.0`` and ``saves = 35`` by default.
    """
    p = Plate(**{"resolution": 24, "duration": 14.0, "saves": 35, **plate})
    for name, value in (("inclusion_radius", inclusion_radius), ("load_rate", load_rate)):
        _checks.positive(name, value)
    if not inclusion_radius < 0.25:
        raise ValueError(f"inclusion_radius must be < 0.25 H, got {inclusion_radius!r}")
    data = p.data("nucleation_plate")
    data["mask"] = {"disks": [[0.5 * data["grid"]["size"][0], 0.5, inclusion_radius]]}
    data["loading"] = {"collar": {"amplitude": load_rate * p.duration, "ramp": p.duration, "faces": "y"}}
    return Scene.from_dict(data, "nucleation_plate")


def nucleation_plate(**kwargs):
    """Nucleation without a notch: a sheared plate with a clamped circular hole; returns ``(model, u0, v0, run)``.

    The collar (dirichlet, and the masked-out disk of radius ``inclusion_radius`` at the
    plate's centre, a rigid inclusion) holds ``U(t) phi(x)`` with ``U = load_rate t`` (m/s),
    ``phi = +-1`` on the faces ``y = H, 0``, ``2y/H - 1`` on the side collars (the uniform
    shear) and 0 in the inclusion. The inclusion doubles the shear strain ``du/dr`` at its
    top and bottom (``u = gamma (r - a^2/r) sin(theta)``), where a crack along ``x`` should
    appear. ``resolution`` nodes across ``H = 1``; other arguments as for :func:`nucleation_scene`.
    """
    return _run_of(nucleation_scene(**kwargs))


def _run_of(scene: Scene):
    u0, v0 = scene.initial()
    return scene.model(), u0, v0, scene.simulate_kwargs()


def crack_tip(model: Model, P: Array, *, origin: tuple[float, float], threshold: float = 0.2) -> Array:
    """Position ``(2,)`` (m) of the damaged node (``P > threshold``) farthest from ``origin`` (the crack's mouth).

    ``origin`` itself when no node is damaged. ``threshold`` is a damage level in ``[0, 1)``.
    """
    _threshold(threshold)
    x = model.grid.coordinates()
    o = jnp.asarray(origin, x.dtype)
    d = jnp.where(P > threshold, jnp.linalg.norm(x - o, axis=-1), -1.0)
    k = jnp.argmax(d)
    return jnp.where(jnp.max(d) > 0, x.reshape(-1, 2)[k], o)


def track_crack(model: Model, solution, *, origin, collar=None, threshold: float = 0.2) -> dict:
    """Crack tip versus time of a run: ``t``, ``tip`` ``(n, 2)``, ``speed`` ``(n,)`` (m/s), ``damage`` of the last save.

    ``collar`` is the scene's ``boundary_displacement`` (needed for dirichlet runs). The
    speed is the slope of a least-squares line through the tip's distance from ``origin``
    over 5 saves (3 at the ends): tip positions move by whole spacings. ``threshold`` in ``[0, 1)``
    as for :func:`crack_tip`.
    """
    _threshold(threshold)
    xc = model.collar_coordinates()

    def per_save(t, u):
        P = damage(model, u, collar=None if collar is None else collar(t, xc))
        return P, crack_tip(model, P, origin=origin, threshold=threshold)

    fields, tip = jax.jit(jax.vmap(per_save))(solution.t, solution.u)
    tip, t = np.asarray(tip), np.asarray(solution.t)
    dist = np.hypot(*(tip - np.asarray(origin)).T)
    speed = np.zeros_like(dist)
    for i in range(len(t)):
        lo, hi = max(0, i - 2), min(len(t), i + 3)
        speed[i] = np.polyfit(t[lo:hi], dist[lo:hi], 1)[0] if hi - lo >= 2 else 0.0
    return dict(t=t, tip=tip, speed=speed, damage=np.asarray(fields[-1]))


def _threshold(threshold) -> None:
    """Refuse a damage threshold outside ``[0, 1)`` (damage is in ``[0, 1]``: 1 or more marks no node)."""
    _checks.finite("threshold", threshold, minimum=0.0)
    _checks.scalar("threshold", threshold)
    if not float(threshold) < 1.0:
        raise ValueError(f"threshold must be a damage level in [0, 1), got {threshold!r}")


def _per_save(model, solution, collar, fn):
    """``fn(u, g)`` over the saves of a run, compiled once (``g`` the collar displacement at each save)."""
    xc = model.collar_coordinates()
    return jax.jit(jax.vmap(lambda t, u: fn(u, None if collar is None else collar(t, xc))))(solution.t, solution.u)


def path_deviation(model: Model, P: np.ndarray, *, line_y: float, x_from: float, threshold: float = 0.2) -> float:
    """Largest distance (m) of the damage-weighted centroid of a column from ``y = line_y``, over damaged columns past ``x_from``.

    ``threshold`` in ``[0, 1)`` as for :func:`crack_tip`.
    """
    _threshold(threshold)
    x = np.asarray(model.grid.coordinates())
    w = np.where(P > threshold, P, 0.0)
    cols = (w.sum(axis=1) > 0) & (x[:, 0, 0] > x_from)
    if not cols.any():
        return 0.0
    yc = (w[cols] * x[cols, :, 1]).sum(axis=1) / w[cols].sum(axis=1)
    return float(np.max(np.abs(yc - line_y)))


def _principal_axis(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    centre = (weights[:, None] * points).sum(0) / weights.sum()
    d = points - centre
    cov = (weights[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0)
    return np.linalg.eigh(cov)[1][:, -1]


def nucleation_report(model: Model, solution, *, collar=None, directions: int = 72, later: int = 5) -> dict:
    """Where and along which direction the crack first appears, against ``A_nu`` just before the onset.

    ``onset_save`` is the first save with a critically stretched bond; ``A_nu`` is taken
    at the save before it. ``distance`` (m) runs from the node maximizing ``A_nu`` to the
    nearest node with a critical bond at the onset; ``angle_deg`` is the angle (mod 180)
    between ``A_nu``'s direction there and the principal axis of the damage within
    ``2 eps`` of that node, ``later`` saves after the onset (or at the last save). Fewer than
    3 damaged nodes there define no axis: a ``ValueError`` (run longer or raise ``later``).
    """
    later = _checks.integer("later", later, minimum=0)
    xc = model.collar_coordinates()

    def g(k):
        return None if collar is None else collar(jnp.asarray(solution.t[k]), xc)

    counts = np.asarray(_per_save(model, solution, collar, lambda u, gk: jnp.sum(critical_count(model, u, collar=gk))))
    onset = next((k for k, c in enumerate(counts) if c > 0), None)
    if onset is None or onset == 0:
        raise ValueError("nucleation_report needs a run whose first critically stretched bond appears after its first save")
    x = np.asarray(model.grid.coordinates())
    nuc = nucleation(model, solution.u[onset - 1], directions=directions, collar=g(onset - 1))
    a = np.where(model.grid.mask, np.asarray(nuc.a_max), -np.inf)
    best = np.unravel_index(np.argmax(a), a.shape)
    sites = x[np.asarray(critical_count(model, solution.u[onset], collar=g(onset))) > 0]
    distance = float(np.min(np.hypot(*(sites - x[best]).T)))
    k = min(onset + later, len(solution.t) - 1)
    P = np.asarray(damage(model, solution.u[k], collar=g(k)))
    near = (P > 0) & (np.hypot(*(x - x[best]).transpose(2, 0, 1)) < 2.0 * float(model.material.horizon))
    nu = np.asarray(nuc.direction)[best]
    if near.sum() < 3:
        raise ValueError(
            f"nucleation_report: {int(near.sum())} damaged nodes within 2 eps of the predicted site at save {k} "
            f"(t = {float(solution.t[k]):.4g} s), 3 needed for the crack's direction; raise later (= {later}) or run longer"
        )
    axis = _principal_axis(x[near], P[near])
    angle = float(np.degrees(np.arccos(min(1.0, abs(float(axis @ nu))))))
    return dict(
        onset_save=onset,
        onset_time=float(solution.t[onset]),
        a_max_before=float(a[best]),
        predicted_site=x[best].tolist(),
        predicted_direction=nu.tolist(),
        first_critical_sites=sites.tolist(),
        distance=distance,
        angle_deg=angle,
    )
