r"""Scenes: one description of a run (TOML file or Python data), and the model, initial data and loads it builds.

A :class:`Scene` holds validated scene data (the schema of :mod:`peridax.scene._schema`:
grid, mask, notch, quadrature, material or calibration, initial data, loads,
irreversible bonds, time, outputs, health limits). It is made from TOML
(:meth:`Scene.from_toml`, :func:`load` for embedded scenes and files) or from a
dict (:meth:`Scene.from_dict`), and builds the arguments of :func:`peridax.simulate`:
:meth:`Scene.model`, :meth:`Scene.initial`, :meth:`Scene.simulate_kwargs`
(:meth:`Scene.build` gives them all as a :class:`Setup`). The fields themselves are
described in :mod:`peridax.scene._fields`. The time step is
``dt = duration / steps <= dt_fraction * model.stable_time_step()``,
``steps = saves * steps_per_save`` (``time.fit = "dt"``: ``dt = dt_fraction *
model.stable_time_step()`` and the same step count, the run ending at ``steps dt >= duration``).

Values the schema accepts but the run cannot represent are refused before any work
or file: a step count past ``2**31 - 1`` (the step counter is int32), displacement
and load values whose squares overflow the run's dtype, material parameters (given,
or derived by the calibration) outside the dtype's range.
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .. import _compile
from .._units import unit
from ..integrate import stable_time_step
from ..model import Model
from . import _fields as _scene_fields
from ._errors import SceneError
from ._files import embedded_scene_text, embedded_scenes, read_scene_file
from ._schema import validate
from ._toml import dumps, set_key

material = _scene_fields.material  # the scene's Material from its data (used by calibration's tests and tools)
grid = _scene_fields.grid  # the scene's Grid from its data

DEFAULT = "mode3_edge_crack"
STEP_LIMIT = 2**31 - 1  # the integrator's step counter is int32


@dataclass(frozen=True)
class Scene:
    """A validated scene: ``data`` with defaults filled in, and its ``source`` (file, embedded name, or caller)."""

    data: dict
    source: str

    @classmethod
    def from_toml(cls, text: str, source: str = "<string>", overrides: tuple[str, ...] = (), base: Path | None = None) -> Scene:
        """Read TOML ``text``, apply ``key=value`` overrides (TOML values, bare words as strings), validate.

        ``base``: the folder a relative ``mask.file`` is read from.
        """
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SceneError(source, [("(TOML syntax)", str(e))]) from None
        for item in overrides:
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise SceneError("--set", [(item, "must be key=value, e.g. --set time.duration=1.5")])
            set_key(data, key.strip(), _toml_value(value.strip()))
        return cls(validate(data, source, base), source)

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>", base: Path | None = None) -> Scene:
        """Validate scene data given as nested dicts and lists (the TOML document's structure)."""
        if not isinstance(data, dict):
            raise TypeError(f"data must be a dict of scene tables, got {type(data).__name__}")
        return cls(validate(copy.deepcopy(data), source, base), source)

    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def text(self) -> str:
        """The complete scene as TOML (defaults and ``--set`` overrides included): what a results file stores."""
        return dumps(self.data)

    @cached_property
    def _setup(self) -> Setup:
        return _build(self)

    def build(self) -> Setup:
        """Model, initial data, loads and time step (built once per scene; nothing is compiled for the run yet)."""
        return self._setup

    def model(self) -> Model:
        return self._setup.model

    def initial(self) -> tuple[Array, Array]:
        """``(u0, v0)`` (m, m/s) on the grid."""
        return self._setup.u0, self._setup.v0

    def simulate_kwargs(self) -> dict:
        """Keyword arguments of :func:`peridax.simulate`: ``simulate(scene.model(), *scene.initial(), **kw)`` runs it."""
        return self._setup.simulate_kwargs()


def parse(text: str, source: str, overrides: tuple[str, ...] = (), base: Path | None = None) -> Scene:
    """:meth:`Scene.from_toml` (kept as a function)."""
    return Scene.from_toml(text, source, overrides, base)


def load(scene: str | None = None, overrides: tuple[str, ...] = ()) -> Scene:
    """The embedded scene of that name (default: the mode III edge crack), or the TOML file at that path."""
    name = DEFAULT if scene is None else scene
    if name in embedded_scenes():
        return parse(embedded_scene_text(name), f"{name} (embedded)", overrides)
    return parse(read_scene_file(name), name, overrides, base=Path(name).parent)


def _toml_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


@dataclass(frozen=True)
class Setup:
    """Everything a run needs, built from a :class:`Scene`: the arguments of :func:`peridax.simulate`."""

    scene: Scene
    model: Model
    u0: Array
    v0: Array
    dt: float
    stable_time_step: float  # model.stable_time_step(), s
    saves: int
    steps_per_save: int
    body_force: Callable[[Array, Array], Array] | None
    boundary_displacement: Callable[[Array, Array], Array] | None
    key: Array  # PRNG key data of the scene's seed

    @property
    def steps(self) -> int:
        return self.saves * self.steps_per_save

    @property
    def irreversible(self) -> bool:
        return self.scene.data["irreversible"]

    @property
    def limits(self) -> dict:
        """The scene's health limits (``max_energy_residual``, ``max_displacement``) that are set."""
        return dict(self.scene.data.get("health", {}))

    @property
    def fields(self) -> tuple[str, ...]:
        return tuple(self.scene.data["outputs"]["fields"])

    @property
    def diagnostics(self) -> tuple[str, ...]:
        return tuple(self.scene.data["outputs"]["diagnostics"])

    def simulate_kwargs(self) -> dict:
        """``dt``, ``steps``, ``save_every`` (one save per chunk), the loads, ``irreversible`` and the set limits."""
        run = dict(
            dt=self.dt,
            steps=self.steps,
            save_every=self.steps_per_save,
            boundary_displacement=self.boundary_displacement,
            irreversible=self.irreversible,
        )
        if self.body_force is not None:
            run["body_force"] = self.body_force
        return {**run, **self.limits}

    def collar_at(self, t: float) -> Array | None:
        """Collar displacement at time ``t`` (what diagnostics see at a save), or ``None``."""
        if self.boundary_displacement is None:
            return None
        return _evaluate(
            self.boundary_displacement, jnp.asarray(t, self.u0.dtype), self.model.collar_coordinates().astype(self.u0.dtype)
        )


@_compile.jit
def _evaluate(g: Callable, t: Array, x: Array) -> Array:
    """``g(t, x)`` compiled once per ``g`` (op-by-op evaluation compiles every primitive separately)."""
    return g(t, x)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _initial_displacement(loads: _scene_fields.Frozen, grid, key: Array) -> Array:
    """``u0`` of :func:`peridax.scene._fields.initial_displacement`, one compiled program per distinct ``[initial]``, collar and grid."""
    return _scene_fields.initial_displacement(loads.value, grid, key)


def build(scene: Scene) -> Setup:
    """Model, initial data, loads and time step of ``scene`` (:meth:`Scene.build`)."""
    return scene.build()


def _quadrature(scene: Scene) -> str:
    """The model's quadrature: ``[material] quadrature`` (what a calibrated material was fitted for), else ``quadrature``."""
    s = scene.data
    fitted = s.get("material", {}).get("quadrature")
    if fitted is not None and s["quadrature"] not in ("partial_area", fitted):  # "partial_area": the default
        raise SceneError(
            scene.source,
            [
                (
                    "quadrature",
                    f"{s['quadrature']!r} differs from material.quadrature = {fitted!r}, "
                    "the rule the material was calibrated for",
                )
            ],
        )
    return s["quadrature"] if fitted is None else fitted


def _build(scene: Scene) -> Setup:
    s, dtype = scene.data, jnp.result_type(float)
    given = {k: s["material"][k] for k in ("fp0", "finf", "density", "horizon")} if "material" in s else {}
    _refuse(scene.source, _field_errors(s, dtype) + _calibration_errors(s, dtype) + _range_errors("material", given, dtype))
    try:
        grid = _scene_fields.grid(s)
    except ValueError as e:  # a mask that leaves no node
        raise SceneError(scene.source, [("mask", str(e))]) from None
    try:
        mat = _scene_fields.material(s)
    except ValueError as e:  # a value the material refuses
        raise SceneError(scene.source, [("material" if "material" in s else "calibration", str(e))]) from None
    derived = {"fp0": float(mat.potential.fp0), "finf": float(mat.potential.finf), "density": float(mat.density)}
    _refuse(scene.source, [] if "material" in s else _range_errors("calibration", derived, dtype))
    try:
        model = Model(mat, grid, _quadrature(scene), notch=_notch(s["notch"]))
    except ValueError as e:  # what the schema's cross checks cannot see (a stencil with no bond)
        raise SceneError(scene.source, [("material" if "material" in s else "calibration", str(e))]) from None
    stable = float(stable_time_step(model))
    saves, (per_save, dt) = s["outputs"]["saves"], _time_steps(scene, stable, dtype)
    key = jax.random.PRNGKey(s["seed"])
    loads = {
        "initial": s.get("initial", {}),
        "loading": {"collar": s["loading"]["collar"]} if "collar" in s.get("loading", {}) else {},
    }
    u0 = _initial_displacement(_scene_fields.Frozen(loads), grid, key)
    return Setup(
        scene=scene,
        model=model,
        u0=u0,
        v0=jnp.zeros_like(u0),
        dt=dt,
        stable_time_step=stable,
        saves=saves,
        steps_per_save=per_save,
        body_force=_scene_fields.body_force(s.get("loading", {}).get("body_force")),
        boundary_displacement=_scene_fields.collar(s, grid) if grid.boundary == "dirichlet" else None,
        key=key,
    )


def _notch(lines: list) -> list | None:
    """The Model's ``notch``: ``None``, one polyline, or several."""
    if not lines:
        return None
    return lines[0] if len(lines) == 1 else lines


def _refuse(source: str, errors: list) -> None:
    if errors:
        raise SceneError(source, errors)


def _time_steps(scene: Scene, stable: float, dtype) -> tuple[int, float]:
    """``(steps per save, dt)``: ``ceil(duration / (saves dt_max))`` steps; refused when the step count or ``dt`` cannot be represented."""
    t, saves = scene.data["time"], scene.data["outputs"]["saves"]
    per_save = t["duration"] / (saves * t["dt_fraction"] * stable)
    if not math.isfinite(per_save) or saves * math.ceil(per_save) > STEP_LIMIT:
        _refuse(
            scene.source,
            [
                (
                    "time.duration",
                    f"gives {saves} saves x {per_save:.4g} steps at dt <= {t['dt_fraction']:g} x the stable step {stable:.4g} s: "
                    f"more than {STEP_LIMIT} steps (the step counter is int32); got {t['duration']:g} s",
                )
            ],
        )
    per_save = max(1, math.ceil(per_save))
    dt = t["duration"] / (saves * per_save) if t["fit"] == "duration" else t["dt_fraction"] * stable
    if not _representable(dt, dtype) or dt == 0:
        _refuse(
            scene.source,
            [("time.duration", f"gives dt = {dt:.4g} s, not a positive {np.dtype(dtype).name}; got {t['duration']:g} s")],
        )
    return per_save, dt


def _representable(value: float, dtype, bound: float | None = None) -> bool:
    """``value`` is finite, and 0 or between the dtype's smallest normal number and ``bound`` (default: its largest)."""
    f = np.finfo(dtype)
    top = float(f.max) if bound is None else bound
    return math.isfinite(value) and (value == 0 or float(f.tiny) <= abs(value) <= top)


def _field_errors(s: dict, dtype) -> list:
    """Displacement and load values whose squares (energies) would overflow the run's dtype."""
    bound = math.sqrt(float(np.finfo(dtype).max))
    initial, loading = s.get("initial", {}), s.get("loading", {})
    values = [(f"initial.cracks[{i}].jump", c["jump"]) for i, c in enumerate(initial.get("cracks", []))]
    values += [("initial.wave.amplitude", initial["wave"]["amplitude"])] if "wave" in initial else []
    values += [("initial.noise", initial.get("noise", 0.0))]
    values += [(f"loading.collar.{k}", loading["collar"][k]) for k in ("amplitude", "start")] if "collar" in loading else []
    values += [("loading.body_force.amplitude", loading["body_force"]["amplitude"])] if "body_force" in loading else []
    return [
        (k, f"must be at most {bound:.4g} in magnitude (its square must be a finite {np.dtype(dtype).name}); got {v:g}")
        for k, v in values
        if not _representable(v, dtype, bound)
    ]


def _calibration_errors(s: dict, dtype) -> list:
    """``[calibration]`` targets whose derived density ``G / c_s^2`` is not a positive number of the dtype."""
    c = s.get("calibration")
    if c is None or "wave_speed" not in c:
        return []
    speed2 = c["wave_speed"] * c["wave_speed"]
    density = c["shear_modulus"] / speed2 if speed2 > 0 else math.inf
    if _representable(density, dtype) and density > 0:
        return []
    return [
        (
            "calibration.wave_speed",
            f"gives the density G / c_s^2 = {density:.4g} {unit('density')}, outside the {np.dtype(dtype).name} range "
            f"[{float(np.finfo(dtype).tiny):.4g}, {float(np.finfo(dtype).max):.4g}]; got {c['wave_speed']:g} {unit('wave_speed')}",
        )
    ]


def _range_errors(table: str, values: dict, dtype) -> list:
    """Material parameters (given in ``[material]``, or derived by the calibration) outside the dtype's range."""
    f = np.finfo(dtype)
    return [
        (
            f"{table}.{k}" if table == "material" else table,
            f"gives {k} = {v:.4g}, outside the {np.dtype(dtype).name} range [{float(f.tiny):.4g}, {float(f.max):.4g}]",
        )
        for k, v in values.items()
        if not (_representable(v, dtype) and v > 0)
    ]
