r"""Scenes: a validated TOML description of a run, and the model, initial data and loads it builds.

The schema lives in :mod:`peridax._schema`; this module turns a valid scene into
the arguments of :func:`peridax.simulate`:

* material from its parameters, or from measured constants by the continuum
  relations of docs/physics.md §2: ``fp0 = G / (2 pi M_2)``, ``finf = G_c / (4 M_2)``,
  ``rho = G / c_s^2``;
* initial displacement ``u0 = sum_cracks crack_opening(grid, points, jump) + A sin sin + noise``;
* a dirichlet collar ``g(t, x) = u_init(x) + U(t) s(x)``: the initial field
  continued into the collar (so a pre-crack from an edge stays open through it)
  plus the ramp ``U(t) = U_0 + (U_max - U_0) min(t / ramp, 1)`` times
  ``s = clip(2 y / L_y - 1, -1, 1)`` (``+U`` on the face ``y = L_y``, ``-U`` on
  ``y = 0``, linear on the side faces). The pre-load ``U_0 s(x)`` is part of the
  initial displacement: it keeps a pre-crack open (the model has no memory: a
  crack whose opening falls below the critical stretch heals);
* a Gaussian body force ``b = A min(t / ramp, 1) exp(-|x - c|^2 / r^2)``;
* the time step ``dt = duration / steps <= dt_fraction * model.stable_time_step()``,
  ``steps = saves * steps_per_save``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from . import _compile, io
from ._calibrate import calibrate
from ._chunked import stable_time_step
from ._cracks import crack_opening, subtended_angle
from ._grid import Grid
from ._influence import AbstractInfluence, Constant, Linear, Polynomial
from ._material import Material
from ._model import Model
from ._potentials import Arctan, Exponential, Rational
from ._schema import SceneError, dumps, set_key, validate

DEFAULT = "mode3_edge_crack"
_POTENTIALS = {"exponential": Exponential, "arctan": Arctan, "rational": Rational}


@dataclass(frozen=True)
class Scene:
    """A validated scene: ``data`` with defaults filled in, its ``source`` and its TOML ``text``."""

    data: dict
    source: str

    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def text(self) -> str:
        """The complete scene as TOML (defaults and ``--set`` overrides included): what a results file stores."""
        return dumps(self.data)


def parse(text: str, source: str, overrides: tuple[str, ...] = ()) -> Scene:
    """Read TOML ``text``, apply ``key=value`` overrides (values in TOML syntax, bare words as strings), validate."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(source, [("(TOML syntax)", str(e))]) from None
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SceneError("--set", [(item, "must be key=value, e.g. --set time.duration=1.5")])
        set_key(data, key.strip(), _toml_value(value.strip()))
    return Scene(validate(data, source), source)


def load(scene: str | None = None, overrides: tuple[str, ...] = ()) -> Scene:
    """The embedded scene of that name (default: the mode III edge crack), or the TOML file at that path."""
    name = DEFAULT if scene is None else scene
    if name in io.embedded_scenes():
        return parse(io.embedded_scene_text(name), f"{name} (embedded)", overrides)
    return parse(io.read_scene_file(name), name, overrides)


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
    def fields(self) -> tuple[str, ...]:
        return tuple(self.scene.data["outputs"]["fields"])

    @property
    def diagnostics(self) -> tuple[str, ...]:
        return tuple(self.scene.data["outputs"]["diagnostics"])

    def collar_at(self, t: float) -> Array | None:
        """Collar displacement at time ``t`` (what diagnostics see at a save), or ``None``."""
        if self.boundary_displacement is None:
            return None
        return _evaluate(self.boundary_displacement, jnp.asarray(t, self.u0.dtype), self.model.collar_coordinates().astype(self.u0.dtype))


@_compile.jit
def _evaluate(g: Callable, t: Array, x: Array) -> Array:
    """``g(t, x)`` compiled once per ``g`` (op-by-op evaluation compiles every primitive separately)."""
    return g(t, x)



def build(scene: Scene) -> Setup:
    """Model, initial data, loads and time step of ``scene`` (host work; nothing is compiled for the run yet)."""
    s = scene.data
    (nx, ny), (lx, _) = s["grid"]["shape"], s["grid"]["size"]  # equal spacings are checked by the schema
    grid = Grid(shape=(nx, ny), spacing=lx / nx, boundary=s["grid"]["boundary"])
    try:
        model = Model(material(s), grid, s["material"]["quadrature"] if "material" in s else "partial_area")
    except ValueError as e:  # what the schema's cross checks cannot see (a stencil with no bond)
        raise SceneError(scene.source, [("material" if "material" in s else "calibration", str(e))]) from None
    key = jax.random.PRNGKey(s["seed"])
    u_init = _initial_field(s.get("initial", {}))
    u0 = jax.jit(lambda key: _initial_displacement(s, grid, u_init, key))(key)
    t = s["time"]
    stable = float(stable_time_step(model))
    dt_max = t["dt_fraction"] * stable
    saves = s["outputs"]["saves"]
    per_save = max(1, math.ceil(t["duration"] / (saves * dt_max)))
    return Setup(
        scene=scene,
        model=model,
        u0=u0,
        v0=jnp.zeros_like(u0),
        dt=t["duration"] / (saves * per_save),
        stable_time_step=stable,
        saves=saves,
        steps_per_save=per_save,
        body_force=_body_force(s.get("loading", {}).get("body_force")),
        boundary_displacement=_collar(s, u_init) if grid.boundary == "dirichlet" else None,
        key=key,
    )


def material(s: dict) -> Material:
    """The scene's :class:`Material`: from ``[material]``, or by :func:`peridax.calibrate` from ``[calibration]`` (continuum)."""
    if "material" in s:
        m = s["material"]
        J = _influence(m["influence"])
        return Material(potential=_POTENTIALS[m["potential"]](fp0=m["fp0"], finf=m["finf"]), influence=J, horizon=m["horizon"], density=m["density"])
    c = s["calibration"]
    fit = calibrate(
        shear_modulus=c["shear_modulus"], wave_speed=c["wave_speed"], energy_release_rate=c["energy_release_rate"],
        horizon=c["horizon"], potential=c["potential"], influence=_influence(c["influence"]),
    )
    return fit.material


def _influence(spec) -> AbstractInfluence:
    if spec == "constant":
        return Constant()
    if spec == "linear":
        return Linear()
    return Polynomial(jnp.asarray(spec, jnp.result_type(float)))


def _initial_displacement(s: dict, grid: Grid, u_init: Callable, key: Array) -> Array:
    """``u0``: standing wave + pre-cracks + collar pre-load + seeded noise, on the body's nodes."""
    dtype = jnp.result_type(float)
    u0 = jnp.asarray(u_init(grid, grid.coordinates()), dtype)
    for crack in s.get("initial", {}).get("cracks", []):
        u0 = u0 + crack_opening(grid, crack["points"], crack["jump"]).astype(dtype)
    load = s.get("loading", {}).get("collar")
    if load is not None:
        u0 = u0 + load["start"] * _face_profile(load, grid.extent, grid.coordinates()).astype(dtype)
    noise = s.get("initial", {}).get("noise", 0.0)
    if noise > 0:
        u0 = u0 + jax.random.uniform(key, grid.shape, dtype, -noise, noise)
    return u0


def _initial_field(initial: dict) -> Callable:
    """``u_init(grid, x)`` without the cracks and noise: the standing wave (zero without one)."""
    wave = initial.get("wave")

    def u_init(grid: Grid, x: Array) -> Array:
        if wave is None:
            return jnp.zeros(x.shape[:-1], x.dtype)
        (lx, ly), (k1, k2) = grid.extent, wave["modes"]
        return wave["amplitude"] * jnp.sin(2 * jnp.pi * k1 * x[..., 0] / lx) * jnp.sin(2 * jnp.pi * k2 * x[..., 1] / ly)

    return u_init


def _ramp(amplitude: float, ramp: float, t: Array, start: float = 0.0) -> Array:
    return start + (amplitude - start) * (jnp.minimum(t / ramp, 1.0) if ramp > 0 else 1.0)


def _face_profile(load: dict, extent: tuple[float, float], x: Array) -> Array:
    """``s(x) = clip(2 y / L_y - 1, -1, 1)`` (faces ``"y"``; ``x`` for faces ``"x"``)."""
    axis = 1 if load["faces"] == "y" else 0
    return jnp.clip(2 * x[..., axis] / extent[axis] - 1, -1.0, 1.0)


def _collar(s: dict, u_init: Callable) -> Callable | None:
    """``g(t, x)``: the initial field (cracks included) continued into the collar, plus the face ramp."""
    cracks = s.get("initial", {}).get("cracks", [])
    load = s.get("loading", {}).get("collar")
    if not cracks and "wave" not in s.get("initial", {}) and load is None:
        return None
    (nx, ny), (lx, ly) = s["grid"]["shape"], s["grid"]["size"]
    grid = Grid(shape=(nx, ny), spacing=lx / nx, boundary="dirichlet")

    def collar(t: Array, x: Array) -> Array:
        g = u_init(grid, x)
        for crack in cracks:
            g = g + crack["jump"] * subtended_angle(x, crack["points"]) / (2 * math.pi)
        if load is not None:
            g = g + _ramp(load["amplitude"], load["ramp"], t, load["start"]) * _face_profile(load, (lx, ly), x)
        return g

    return collar


def _body_force(spec: dict | None) -> Callable | None:
    if spec is None:
        return None
    centre = tuple(spec["center"])

    def body_force(t: Array, x: Array) -> Array:
        r2 = (x[..., 0] - centre[0]) ** 2 + (x[..., 1] - centre[1]) ** 2
        return _ramp(spec["amplitude"], spec["ramp"], t) * jnp.exp(-r2 / spec["radius"] ** 2)

    return body_force
