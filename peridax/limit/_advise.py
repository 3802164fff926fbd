"""The speed-accuracy trade as a tool: the cheapest settings of a scene that meet stated error targets.

Candidates are ``m = horizon / h`` (the material's horizon stays, so ``m`` sets the grid), the
quadrature, ``dt / stable_time_step()`` and the dtype. Each candidate's error is predicted by the
model's own formulas where they exist (docs/physics.md §5: the discrete dispersion and
``G_h / G``, ``G_c,h / G_c``; velocity Verlet's ``O(dt^2)`` phase error) and by short pilot runs
where they do not (the energy balance, the crack tip); its cost by a measured bond-update rate
and a fixed cost per call and per save (short timed runs, :class:`peridax.limit._pilot.Cost`) and
:func:`peridax.batch.sweep_memory`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import _memory
from .. import scene as _scene
from .._stencil import QUADRATURES
from ..batch._memory import sweep_memory
from . import _pilot
from ._local import verlet_frequency, wave_vector

TARGETS = {
    "wave_speed": "|W / w - 1| at the scene's wavenumber: W Verlet's frequency of model.angular_frequency(k), w = material.dispersion(|k|)",
    "energy_balance": "max |energy residual| over the run, from pilots at two dt: C dt^p",
    "crack_tip": "max tip position error over the crack's run length, from pilots at three m against their extrapolated track: e (m3 / m)^p",
    "shear_modulus": "|G_h / G - 1| of the quadrature",
    "energy_release_rate": "|G_c,h / G_c - 1| of the quadrature",
}
PILOTED = ("energy_balance", "crack_tip")
RATIOS = (2, 3, 4, 6)
FRACTIONS = (0.9, 0.6, 0.3)


@dataclass(frozen=True)
class Candidate(_pilot.Setting):
    """One :class:`peridax.limit._pilot.Setting` with its predicted cost and errors."""

    seconds: float  # predicted wall time: Cost.seconds, call + nodes x offsets x (steps + save_steps x saves) / rate
    memory: int  # predicted bytes: sweep_memory(...).total
    errors: dict  # target name -> predicted error

    def overrides(self) -> tuple[str, ...]:
        """The ``--set`` overrides (``peridax run SCENE --set ...``) that give this setting."""
        nx, ny = self.shape
        return (f"grid.shape=[{nx}, {ny}]", f"quadrature={self.quadrature}", f"time.dt_fraction={self.dt_fraction:g}")

    def meets(self, targets: Mapping[str, float]) -> bool:
        return all(self.errors[name] <= value for name, value in targets.items())


@dataclass(frozen=True)
class Recommendation:
    """The cheapest :class:`Candidate` meeting every target, the next ones, the rate and pilots behind the predictions."""

    best: Candidate
    runners_up: tuple[Candidate, ...]
    targets: dict
    rate: dict  # dtype -> measured bond updates per second
    cost: dict  # dtype -> the _pilot.Cost behind each prediction (pass it as ``rate=`` to reuse it)
    pilots: tuple[_pilot.Pilot, ...]
    candidates: tuple[Candidate, ...]  # every candidate within the budget, cheapest first

    def table(self) -> str:
        """The recommendation and runners-up as a text table, then the pilots and their wall times."""
        names = list(self.targets)
        head = (
            f"{'':>2} {'m':>2} {'grid':>9} {'quadrature':>23} {'dt/stable':>9} {'dtype':>7} {'steps':>6} {'time s':>8} {'MiB':>7}"
        )
        lines = [head + "".join(f" {n:>19}" for n in names)]
        lines.append(f"{'':>2} {'target':>77}" + "".join(f" {self.targets[n]:>19.3g}" for n in names))
        for tag, c in [("*", self.best), *(("", c) for c in self.runners_up)]:
            grid = f"{c.shape[0]}x{c.shape[1]}"
            row = f"{tag:>2} {c.m:>2} {grid:>9} {c.quadrature:>23} {c.dt_fraction:>9.2g} {c.dtype:>7} {c.steps:>6} {c.seconds:>8.3g} {c.memory / 2**20:>7.1f}"
            lines.append(row + "".join(f" {c.errors[n]:>19.3g}" for n in names))
        lines.append("rate (bond updates/s): " + ", ".join(f"{d} {r:.3g}" for d, r in self.rate.items()))
        lines.append(
            "cost per call, per save: "
            + ", ".join(f"{d} {c.call_s:.3g} s, {c.save_steps:.3g} steps" for d, c in self.cost.items())
        )
        lines += [
            f"pilot {p.purpose}: {p.shape[0]}x{p.shape[1]}, m = {p.m}, {p.quadrature}, dt = {p.dt_fraction:g} stable, {p.dtype}, {p.steps} steps: {p.wall_s:.2f} s"
            for p in self.pilots
        ]
        return "\n".join(lines)


def recommend(
    scene,
    targets: Mapping[str, float],
    *,
    budget: Mapping[str, float] | None = None,
    dtypes: Sequence[str] | None = None,
    pilot: bool = True,
    ratios: Sequence[int] = RATIOS,
    fractions: Sequence[float] = FRACTIONS,
    quadratures: Sequence[str] | None = None,
    rate: float | Mapping[str, float | _pilot.Cost] | None = None,
) -> Recommendation:
    """The cheapest setting of ``scene`` whose predicted errors meet every target, within the budget.

    Arguments: ``scene`` a :class:`peridax.scene.Scene`, an embedded scene name or a TOML path;
    ``targets`` ``{name: largest relative error}``, names of ``TARGETS``, values in (0, 1);
    ``budget`` ``{"seconds": s, "memory": bytes}`` (default: one hour, the host's memory);
    ``dtypes`` (default float32, and float64 when x64 is on); ``pilot`` allows the pilot runs
    that ``energy_balance`` and ``crack_tip`` need; ``ratios`` the ``m`` and ``fractions`` the
    ``dt / stable_time_step()`` tried, ``quadratures`` the rules (default: all, or the one a
    calibrated material was fitted for; the first is the pilots'); ``rate`` bond updates per second, one number or
    ``{dtype: rate}`` (no cost per call or save then), or ``{dtype: Cost}`` (a previous
    recommendation's ``cost``); default: measured by short timed runs per dtype
    (:func:`peridax.limit._pilot.bond_rates`). Cost = ``t_call + nodes x offsets x (steps +
    save_steps x saves) / rate`` (s: a fixed time per call, one per step, one per save, the last in
    steps of the same grid) and ``sweep_memory(model, steps=...)`` (bytes).

    Raises ``ValueError`` for an unknown target or dtype, an out-of-range value, and a target set
    that no candidate within the budget meets (naming the best reachable error of each target).
    """
    targets = _check_targets(targets, pilot)
    limits = _check_budget(budget)
    dtypes = _check_dtypes(dtypes)
    ratios, fractions = _check_grid("ratios", ratios, int, 1), _check_grid("fractions", fractions, float, 0.0)
    rate = _check_rate(rate, dtypes)
    scene = scene if isinstance(scene, _scene.Scene) else _scene.load(_check_name(scene))
    if "crack_tip" in targets and not scene.data["notch"]:
        raise ValueError(f"target crack_tip needs a scene with a notch (its pre-crack); {scene.name!r} has none")
    if "crack_tip" in targets and len(ratios) < 3:
        raise ValueError(f"ratios = {list(ratios)}: the crack tip's estimate needs at least three m (its observed order)")
    rules = _check_quadratures(scene, quadratures)
    setups = {(m, q): _setup(scene, m, q) for m in ratios for q in rules}
    costs, pilots = _rates(setups[min(ratios), rules[0]], dtypes, rate)
    laws = _laws(setups, targets, sorted(ratios), fractions, rules[0], pilots)
    everything = [_candidate(s, f, d, targets, laws, costs[d]) for s in setups.values() for f in fractions for d in dtypes]
    within = sorted((c for c in everything if c.seconds <= limits["seconds"] and c.memory <= limits["memory"]), key=_cost)
    good = [c for c in within if c.meets(targets)]
    if not good:
        _refuse(targets, limits, within, sorted(everything, key=_cost))
    rates = {d: c.rate for d, c in costs.items()}
    return Recommendation(good[0], tuple(good[1:6]), dict(targets), rates, costs, tuple(pilots), tuple(within))


def _cost(c: Candidate) -> tuple[float, int]:
    return (c.seconds, c.memory)


def _check_targets(targets, pilot: bool) -> dict:
    if not isinstance(targets, Mapping) or not targets:
        raise TypeError(f"targets must be a non-empty mapping {{name: error}} of {', '.join(TARGETS)}; got {targets!r}")
    for name, value in targets.items():
        if name not in TARGETS:
            raise ValueError(f"unknown target {name!r}; supported: {', '.join(TARGETS)}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 1:
            raise ValueError(f"target {name} = {value!r} must be a relative error in (0, 1)")
        if name in PILOTED and not pilot:
            raise ValueError(f"target {name} is predicted from pilot runs, and pilot=False forbids them")
    return {k: float(v) for k, v in targets.items()}


def _check_budget(budget) -> dict:
    limits = {"seconds": 3600.0, "memory": float(_memory.host_memory() or 2**40)}
    for key, value in dict(budget or {}).items():
        if key not in limits:
            raise ValueError(f"unknown budget {key!r}; supported: seconds (wall time, s), memory (bytes)")
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise ValueError(f"budget {key} = {value!r} must be a positive number")
        limits[key] = float(value)
    return limits


def _check_dtypes(dtypes) -> tuple[str, ...]:
    x64 = jnp.result_type(float) == jnp.float64
    allowed = ("float32", "float64") if x64 else ("float32",)
    chosen = allowed if dtypes is None else tuple(np.dtype(d).name for d in dtypes)
    bad = [d for d in chosen if d not in allowed]
    if bad or not chosen:
        why = "" if x64 else " (float64 needs jax_enable_x64)"
        raise ValueError(f"dtypes {list(chosen)!r}: each must be one of {list(allowed)}{why}")
    return chosen


def _check_grid(name: str, values, kind, low) -> tuple:
    values = tuple(values)
    ok = values and all(isinstance(v, int | float) and not isinstance(v, bool) and v > low for v in values)
    if not ok or (kind is int and any(int(v) != v for v in values)) or (kind is float and max(values) > 1):
        allowed = "integers >= 2" if kind is int else "numbers in (0, 1]"
        raise ValueError(f"{name} = {list(values)!r}: must be a non-empty list of {allowed}")
    return tuple(kind(v) for v in values)


def _check_rate(rate, dtypes) -> dict | None:
    """``None`` (measure), or the :class:`~peridax.limit._pilot.Cost` of each dtype (a number is a rate, no fixed costs)."""
    if rate is None:
        return None
    rates = dict(rate) if isinstance(rate, Mapping) else {d: rate for d in dtypes}
    costs = {d: r if isinstance(r, _pilot.Cost) else _pilot.Cost(0.0, r, 0.0) for d, r in rates.items()}
    bad = {d: c for d, c in costs.items() if isinstance(c.rate, bool) or not isinstance(c.rate, int | float) or not c.rate > 0}
    if bad or any(d not in rates for d in dtypes):
        raise ValueError(
            f"rate must be a positive number of bond updates per second (or one per dtype of {list(dtypes)}); got {rate!r}"
        )
    return {d: costs[d] for d in dtypes}


def _check_name(scene) -> str:
    if not isinstance(scene, str):
        raise TypeError(f"scene must be a peridax.scene.Scene, an embedded scene name or a TOML path; got {type(scene).__name__}")
    return scene


def _check_quadratures(scene, quadratures) -> tuple[str, ...]:
    """The rules tried (the scene's first by default); only the fitted one for a material calibrated for a rule."""
    fitted = scene.data.get("material", {}).get("quadrature")
    allowed = (fitted,) if fitted else QUADRATURES
    if quadratures is None:
        return (fitted,) if fitted else (scene.data["quadrature"], *(q for q in QUADRATURES if q != scene.data["quadrature"]))
    chosen = tuple(quadratures)
    if not chosen or any(q not in allowed for q in chosen):
        raise ValueError(f"quadratures {list(chosen)!r}: each must be one of {list(allowed)}")
    return chosen


def _setup(scene, m: int, quadrature: str):
    """The scene at ``h = horizon / m`` (the grid's box kept) with ``quadrature`` (built once per scene text).

    The horizon is the scene's ``[material]`` or ``[calibration]`` one, read without building ``scene``.
    """
    horizon = float((scene.data.get("material") or scene.data["calibration"])["horizon"])
    return _built(scene.text, scene.source, m, quadrature, horizon)


@functools.lru_cache(maxsize=64)
def _built(text: str, source: str, m: int, quadrature: str, horizon: float):
    scene = _scene.Scene.from_toml(text, source)
    (lx, ly), n = scene.data["grid"]["size"], max(1, round(scene.data["grid"]["size"][0] * m / horizon))
    shape = (n, max(1, round(n * ly / lx)))
    data = {**scene.data, "quadrature": quadrature, "grid": {**scene.data["grid"], "shape": list(shape)}}
    if "quadrature" in data.get("material", {}):
        data.pop("quadrature")
    return _scene.Scene.from_dict(data, f"{scene.source} at m = {m}").build()


def _rates(base, dtypes, rate) -> tuple[dict, list]:
    return (rate, []) if rate is not None else _pilot.bond_rates(base, dtypes)


def _laws(setups, targets, ratios, fractions, q, pilots) -> dict:
    """Fitted laws of the piloted targets (pilots with rule ``q``): ``energy_balance`` ``(C, p)``, ``crack_tip`` ``(p, {m: e})``."""
    laws: dict = {}
    dtype = "float64" if jnp.result_type(float) == jnp.float64 else "float32"
    if "energy_balance" in targets:
        c, p, runs = _pilot.energy_law(setups[ratios[0], q], (max(fractions), min(fractions)), dtype)
        laws["energy_balance"] = (c, p)
        pilots += runs
    if "crack_tip" in targets:
        origin, length = _run_length(setups[ratios[0], q].scene)
        p, errors, runs = _pilot.tip_law(tuple(setups[m, q] for m in ratios[:3]), max(fractions), "float32", origin, length)
        laws["crack_tip"] = (p, errors)
        pilots += runs
    return laws


def _run_length(scene) -> tuple[np.ndarray, float]:
    """The notch's first point (tip tracking origin) and the distance from its tip to the box's edge along its last segment."""
    line = np.asarray(scene.data["notch"][0], np.float64)
    tip, d = line[-1], (line[-1] - line[-2]) / np.linalg.norm(line[-1] - line[-2])
    box = np.asarray(scene.data["grid"]["size"], np.float64)
    reach = [((box[i] if d[i] > 0 else 0.0) - tip[i]) / d[i] for i in range(2) if abs(d[i]) > 1e-12]
    return line[0], float(min(t for t in reach if t > 0))


def _candidate(setup, fraction, dtype, targets, laws, cost: _pilot.Cost) -> Candidate:
    model, kw = setup.model, setup.simulate_kwargs()
    duration = kw["dt"] * kw["steps"]
    per_save = max(1, math.ceil(duration / (setup.saves * fraction * setup.stable_time_step)))
    steps, dt = setup.saves * per_save, duration / (setup.saves * per_save)
    nodes, k = math.prod(model.grid.shape), len(model.offsets)
    memory = sweep_memory(model, steps=steps, save_every=per_save, save="state", dtype=dtype).total
    errors = {name: _error(name, setup, dt, steps, dtype, laws) for name in targets}
    seconds = cost.seconds(nodes * k, steps, setup.saves)
    return Candidate.of(model, fraction, dtype, steps, seconds=seconds, memory=memory, errors=errors)


def _error(name: str, setup, dt: float, steps: int, dtype: str, laws: dict) -> float:
    """Predicted error of one target; formula errors are floored at the dtype's epsilon, the energy's at ``eps sqrt(steps)``."""
    model, mat, eps = setup.model, setup.model.material, float(np.finfo(dtype).eps)
    if name == "shear_modulus":
        return abs(float(model.shear_modulus / mat.shear_modulus) - 1) + eps
    if name == "energy_release_rate":
        return abs(float(model.energy_release_rate / mat.energy_release_rate) - 1) + eps
    if name == "wave_speed":
        big_w, w = _frequencies(setup, laws.setdefault("wave_speed", {}))
        return abs(float(verlet_frequency(big_w, dt)) / w - 1) + eps
    if name == "energy_balance":
        c, p = laws[name]
        return c * dt**p + eps * math.sqrt(steps)
    p, errors = laws[name]  # crack_tip: the pilots' errors, e (m3 / m)^p past the finest pilot m3
    m, finest = _pilot.ratio(model), max(errors)
    return errors.get(m, errors[finest] * (finest / m) ** p)


def _frequencies(setup, known: dict) -> tuple:
    """The model's ``W(k)`` and the continuum's ``w(|k|)`` at the scene's wave vector, once per setup of a call (op by op: slow)."""
    if id(setup) not in known:
        model = setup.model
        k = wave_vector(model.grid, tuple(setup.scene.data.get("initial", {}).get("wave", {}).get("modes", (1, 0))))
        known[id(setup)] = (float(_angular_frequency(model, k)), float(_dispersion(model.material, jnp.linalg.norm(k))))
    return known[id(setup)]


@eqx.filter_jit
def _angular_frequency(model, k):
    """``model.angular_frequency(k)`` as one compiled program (op by op, each primitive compiles on its own: seconds)."""
    return model.angular_frequency(k)


@eqx.filter_jit
def _dispersion(material, q):
    """``material.dispersion(q)`` as one compiled program."""
    return material.dispersion(q)


def _refuse(targets: dict, limits: dict, within: list, everything: list) -> None:
    best = {n: min((c.errors[n] for c in within), default=math.inf) for n in targets}
    reach = ", ".join(f"{n} {best[n]:.3g} (target {v:g})" for n, v in targets.items())
    over = next((c for c in everything if c.meets(targets)), None)
    beyond = (
        f"; the cheapest setting that meets them needs {over.seconds:.3g} s and {over.memory / 2**20:.1f} MiB "
        f"(m = {over.m}, {over.quadrature}, dt = {over.dt_fraction:g} stable, {over.dtype})"
        if over
        else "; no candidate meets them at any cost (try more ratios or smaller fractions)"
    )
    raise ValueError(
        f"no setting meets every target within the budget ({limits['seconds']:g} s, {limits['memory'] / 2**20:.0f} MiB): "
        f"best reachable {reach}{beyond}"
    )
