"""The scene-file schema: every key, its type, its allowed values and its default, checked before anything runs.

A scene is a TOML document (read with the standard library's ``tomllib``). The
validator walks it against :data:`SCHEMA`, collects every error with the key's
dotted path in the file (``time.dt_fraction``, ``initial.cracks[0].points``),
the value found and what is allowed, suggests the closest known key for an
unknown one, and raises one :class:`SceneError` listing them all. Nothing is
compiled or written before a scene passes.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._units import unit
from .._units import with_unit as _u
from ..fracture import SAVED_FIELDS, SAVED_SERIES
from ..model import BOUNDARIES, MIN_NODES, POTENTIALS, QUADRATURES, body_problem, vertex_problem
from ._errors import SceneError
from ._values import (
    OPTIONAL,
    REQUIRED,
    Key,
    Table,
    boolean,
    bound_or_off,
    choice,
    choices_list,
    disk,
    influence,
    integer,
    list_of,
    npy_path,
    number,
    numbers_list,
    pair,
    polygon,
    polyline,
    polylines,
    positive,
    rectangle,
    string,
)

FIT_MODELS = ("discrete", "continuum")  # what a calibration fits: the model on the grid, or the continuum

SCHEMA = Table(
    doc="a peridax scene",
    keys={
        "name": Key(string, "short name of the scene (used for the default output folder)"),
        "description": Key(string, "one line on what the scene shows", ""),
        "seed": Key(integer(0), "seed of the random state (initial noise)", 0),
        "quadrature": Key(choice(*QUADRATURES), "quadrature of the discrete model (peridax.Model)", "partial_area"),
        "irreversible": Key(boolean, "bonds past their critical stretch stay softened (a crack cannot heal)", False),
        "notch": Key(polylines, _u("geometric pre-cracks: polylines whose crossing bonds are removed", "position"), []),
        "mask": Table(
            doc="voids cut out of the body D (in a dirichlet grid they belong to the collar, held at u = 0)",
            keys={
                "file": Key(npy_path, "boolean (nx, ny) array of D (true in the body), a .npy file", OPTIONAL),
                "rectangles": Key(list_of(rectangle, "rectangles"), _u("voids [x0, y0, x1, y1]", "position"), []),
                "disks": Key(list_of(disk, "disks"), _u("voids [cx, cy, r]", "position"), []),
                "polygons": Key(list_of(polygon, "polygons"), _u("voids: closed polygons [[x, y], ...]", "position"), []),
            },
        ),
        "health": Table(
            doc="run health limits (peridax.simulate): the run stops with an error naming the step",
            keys={
                "max_energy_residual": Key(
                    bound_or_off,
                    _u(
                        "bound on |energy residual| (relative to the energy put in); unset: peridax.simulate's default 1.0; inf: off",
                        "max_energy_residual",
                    ),
                    OPTIONAL,
                ),
                "max_displacement": Key(bound_or_off, _u("bound on max |u|; inf: off", "max_displacement"), OPTIONAL),
            },
        ),
        "material": Table(
            doc="the peridynamic material by its parameters",
            keys={
                "potential": Key(choice(*POTENTIALS), "bond potential family f"),
                "fp0": Key(positive, _u("f'(0), bond stiffness: initial slope of the potential f", "fp0")),
                "finf": Key(positive, _u("f_inf, limit of f at infinity", "finf")),
                "influence": Key(influence, "influence function J(q)", "linear"),
                "horizon": Key(positive, _u("horizon eps", "horizon")),
                "density": Key(positive, _u("density rho", "density"), 1.0),
                "quadrature": Key(
                    choice(*QUADRATURES),
                    "the quadrature the material was calibrated for (peridax calibrate writes it); the model uses it, "
                    "and a top-level quadrature must agree",
                    OPTIONAL,
                ),
                "fitted_model": Key(
                    choice(*FIT_MODELS),
                    "what the parameters were calibrated for (peridax calibrate writes it): 'discrete' (the model on a "
                    "grid of spacing fitted_spacing; a scene on another spacing is refused) or 'continuum' (any grid)",
                    OPTIONAL,
                ),
                "fitted_spacing": Key(
                    positive, _u("grid spacing of a 'discrete' calibration; must equal the scene's spacing", "spacing"), OPTIONAL
                ),
            },
        ),
        "calibration": Table(
            doc="the material from measured constants (peridax.calibrate, docs/physics.md §2)",
            keys={
                "shear_modulus": Key(positive, _u("shear modulus G", "shear_modulus")),
                "wave_speed": Key(positive, _u("shear wave speed c_s; with G it fixes the density", "wave_speed"), OPTIONAL),
                "density": Key(
                    positive, _u("density rho, when no wave_speed is given (or consistent with it)", "density"), OPTIONAL
                ),
                "energy_release_rate": Key(positive, _u("critical energy release rate G_c", "energy_release_rate")),
                "horizon": Key(positive, _u("horizon eps", "horizon")),
                "potential": Key(choice(*POTENTIALS), "bond potential family f", "exponential"),
                "influence": Key(influence, "influence function J(q)", "linear"),
                "model": Key(
                    choice(*FIT_MODELS),
                    "what the targets are the constants of: 'discrete' (the run's model, on the scene's grid spacing "
                    "and quadrature: G_h, G_c,h, c_s,h) or 'continuum' (the closed form of docs/physics.md §2)",
                    "discrete",
                ),
            },
        ),
        "grid": Table(
            required=True,
            doc="the body and its boundary",
            keys={
                "shape": Key(pair(integer(MIN_NODES), f"integers >= {MIN_NODES}"), "nodes (nx, ny)"),
                "size": Key(
                    pair(positive, "numbers > 0"), _u("side lengths (Lx, Ly); spacing = size / shape", "size"), [1.0, 1.0]
                ),
                "boundary": Key(choice(*BOUNDARIES), "boundary kind"),
            },
        ),
        "initial": Table(
            doc="initial displacement and velocity",
            keys={
                "cracks": Table(
                    array=True,
                    doc="pre-cracks: a jump across a polyline (peridax.fracture.crack_opening)",
                    keys={
                        "points": Key(polyline, _u("vertices; at least one inside the body", "position")),
                        "jump": Key(number(), _u("jump u+ - u-", "jump")),
                    },
                ),
                "wave": Table(
                    doc="standing wave A sin(2 pi k1 x / Lx) sin(2 pi k2 y / Ly)",
                    keys={
                        "amplitude": Key(number(), _u("A", "wave_amplitude")),
                        "modes": Key(pair(integer(1), "integers >= 1"), "(k1, k2)"),
                    },
                ),
                "noise": Key(number(0.0), _u("amplitude of uniform random displacement noise, from the seed", "noise"), 0.0),
            },
        ),
        "loading": Table(
            doc="loads",
            keys={
                "collar": Table(
                    doc="dirichlet collar ramp: +U(t) on one face, -U(t) on the opposite, linear in between",
                    keys={
                        "amplitude": Key(number(), _u("U at the end of the ramp", "collar_amplitude")),
                        "start": Key(
                            number(), _u("U at t = 0, in the initial displacement too: a pre-load", "collar_amplitude"), 0.0
                        ),
                        "ramp": Key(
                            number(0.0), _u("ramp time; U(t) = start + (amplitude - start) min(t / ramp, 1)", "ramp"), 0.0
                        ),
                        "faces": Key(choice("y", "x"), "'y': the faces y = 0, y = Ly; 'x': x = 0, x = Lx", "y"),
                    },
                ),
                "body_force": Table(
                    doc="Gaussian body force b = amplitude min(t / ramp, 1) exp(-|x - center|^2 / radius^2)",
                    keys={
                        "amplitude": Key(number(), _u("peak body force, per unit volume", "body_force_amplitude")),
                        "center": Key(pair(number(), "numbers"), _u("centre", "position")),
                        "radius": Key(positive, _u("radius", "radius")),
                        "ramp": Key(number(0.0), _u("ramp time", "ramp"), 0.0),
                    },
                ),
            },
        ),
        "time": Table(
            required=True,
            doc="time stepping",
            keys={
                "dt_fraction": Key(
                    number(0.0, 1.0, open_low=True), "dt as a fraction of model.stable_time_step(), in (0, 1]", 0.5
                ),
                "duration": Key(positive, _u("simulated time", "duration")),
                "fit": Key(
                    choice("duration", "dt"),
                    "'duration': dt shrinks so that the run ends at duration; "
                    "'dt': dt = dt_fraction x the stable step, the run rounded up to whole saves",
                    "duration",
                ),
            },
        ),
        "outputs": Table(
            doc="what is saved",
            keys={
                "saves": Key(integer(1, 100000), "number of saves after t = 0 (one chunk of the run each)", 20),
                "fields": Key(choices_list(*SAVED_FIELDS), "derived fields saved besides u and v", []),
                "diagnostics": Key(choices_list(*SAVED_SERIES), "scalar time series saved", []),
                "figures": Key(boolean, "draw the figures at the end", True),
                "figure_times": Key(
                    numbers_list, _u("times of the field snapshots; default: 4 evenly spaced", "figure_times"), []
                ),
            },
        ),
    },
    one_of=("material", "calibration"),
)


def validate(scene: dict, source: str, base: Path | None = None) -> dict:
    """Check ``scene`` against :data:`SCHEMA`; return it with defaults filled in, or raise :class:`SceneError`.

    ``base`` is the folder that a relative ``mask.file`` is read from (the scene file's);
    the filled scene holds the absolute path, so that a stored copy reads the same file.
    """
    errors: list[tuple[str, str]] = []
    filled = _walk(scene, SCHEMA, "", errors)
    if not errors:
        _cross_checks(filled, errors)
        _check_mask_file(filled, base, errors)
    if errors:
        raise SceneError(source, errors)
    return filled


def _walk(value: Any, spec: Table, path: str, errors: list) -> Any:
    if spec.array:
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            errors.append((path, f"must be an array of tables ([[{path}]]), got {_show(value)}"))
            return []
        return [_walk_table(v, spec, f"{path}[{i}]", errors) for i, v in enumerate(value)]
    if not isinstance(value, dict):
        errors.append((path or "(top level)", f"must be a table ([{path}]), got {_show(value)}"))
        return {}
    return _walk_table(value, spec, path, errors)


def _walk_table(table: dict, spec: Table, path: str, errors: list) -> dict:
    out = {}
    for name, value in table.items():
        where = f"{path}.{name}" if path else name
        if name not in spec.keys:
            near = difflib.get_close_matches(name, list(spec.keys), n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys here: {', '.join(spec.keys)}"
            errors.append((where, f"unknown key{hint}"))
            continue
        sub = spec.keys[name]
        if isinstance(sub, Table):
            out[name] = _walk(value, sub, where, errors)
            continue
        wrong = sub.check(value)
        if wrong:
            errors.append((where, f"must be {wrong}; got {_show(value)}"))
        out[name] = value
    for name, sub in spec.keys.items():
        where = f"{path}.{name}" if path else name
        if name in out or name in table:
            continue
        if isinstance(sub, Table):
            if sub.required:
                errors.append((where, f"missing required table [{where}] ({sub.doc})"))
        elif sub.default is REQUIRED:
            errors.append((where, f"missing required key ({sub.doc})"))
        elif sub.default is not OPTIONAL:
            out[name] = list(sub.default) if isinstance(sub.default, list) else sub.default
    if spec.one_of:
        present = [k for k in spec.one_of if k in table]
        if len(present) != 1:
            errors.append(
                (
                    " / ".join(spec.one_of),
                    f"exactly one of the tables {', '.join(f'[{k}]' for k in spec.one_of)} is required; got {len(present)}",
                )
            )
    return out


def _cross_checks(s: dict, errors: list) -> None:
    """Rules that tie keys together (geometry, boundary, time); each names the key it blames."""
    (nx, ny), (lx, ly) = s["grid"]["shape"], s["grid"]["size"]
    hx, hy = lx / nx, ly / ny
    if not math.isclose(hx, hy, rel_tol=1e-9):
        errors.append(
            ("grid.size", f"must give equal spacing in x and y (size / shape); got {hx:g} and {hy:g} {unit('spacing')}")
        )
    material = s.get("material") or s.get("calibration")
    assert material is not None  # the schema's one_of: validate runs this only when one is given
    eps = material["horizon"]
    where = "material.horizon" if "material" in s else "calibration.horizon"
    if eps < hx:
        errors.append((where, f"must be >= the grid spacing {hx:g} {unit('spacing')} (m = horizon / spacing >= 1); got {eps:g}"))
    if eps >= min(lx, ly):
        errors.append((where, f"must be smaller than the body's size {min(lx, ly):g} {unit('size')}; got {eps:g}"))
    for i, crack in enumerate(s.get("initial", {}).get("cracks", [])):
        if problem := vertex_problem(crack["points"], (lx, ly)):
            errors.append((f"initial.cracks[{i}].points", f"must {problem}; got {_show(crack['points'])}"))
    for i, line in enumerate(s["notch"]):
        if problem := body_problem(line, (lx, ly)):
            errors.append((f"notch[{i}]", f"must {problem}; got {_show(line)}"))
    _fit_checks(s, hx, errors)
    loading = s.get("loading", {})
    if "collar" in loading and s["grid"]["boundary"] != "dirichlet":
        errors.append(("loading.collar", f"needs grid.boundary = 'dirichlet'; got {s['grid']['boundary']!r}"))
    duration = s["time"]["duration"]
    for t in s.get("outputs", {}).get("figure_times", []):
        if not 0 <= t <= duration:
            errors.append(
                ("outputs.figure_times", f"must lie in [0, time.duration = {duration:g}] {unit('duration')}; got {t:g}")
            )
            break


def _fit_checks(s: dict, spacing: float, errors: list) -> None:
    """A calibration's density source, and a material fitted for a discrete model on another grid spacing (refused)."""
    c = s.get("calibration")
    if c is not None and "wave_speed" not in c and "density" not in c:
        errors.append(("calibration", "needs wave_speed (the density is G / c_s^2) or density; got neither"))
    m = s.get("material")
    if m is None or m.get("fitted_model") != "discrete":
        if m is not None and "fitted_spacing" in m:
            errors.append(("material.fitted_spacing", "needs material.fitted_model = 'discrete'"))
        return
    fitted = m.get("fitted_spacing")
    if fitted is None:
        errors.append(("material.fitted_spacing", "missing: a 'discrete' material names the grid spacing it was fitted on"))
    elif not math.isclose(fitted, spacing, rel_tol=1e-9):
        errors.append(
            (
                "material.fitted_spacing",
                f"the material was calibrated for the discrete model at spacing {fitted:g} {unit('spacing')} "
                f"(m = horizon / spacing = {m['horizon'] / fitted:g}), but this grid's spacing is {spacing:g} "
                f"(m = {m['horizon'] / spacing:g}), where its G_h and G_c,h differ; calibrate again for this grid "
                "(peridax calibrate --spacing, or a [calibration] table), or remove fitted_model and fitted_spacing "
                "to run these parameters as they are",
            )
        )


def _check_mask_file(s: dict, base: Path | None, errors: list) -> None:
    """``mask.file``: made absolute, and a boolean array of the grid's shape (read without pickle)."""
    name = s.get("mask", {}).get("file")
    if name is None:
        return
    path = Path(name) if Path(name).is_absolute() or base is None else Path(base) / name
    s["mask"]["file"] = str(path.resolve())
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)  # header only: no data read yet
        shape, dtype = array.shape, array.dtype
    except (OSError, ValueError) as e:
        errors.append(("mask.file", f"must be a readable .npy file; {path}: {e}"))
        return
    if dtype != np.bool_ or tuple(shape) != tuple(s["grid"]["shape"]):
        errors.append(
            (
                "mask.file",
                f"must hold a boolean array of shape grid.shape = {tuple(s['grid']['shape'])}; {path} holds {dtype} {tuple(shape)}",
            )
        )


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) < 60 else text[:57] + "..."
