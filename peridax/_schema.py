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
from dataclasses import dataclass, field
from typing import Any, Callable

REQUIRED = object()


class SceneError(ValueError):
    """A scene file that does not match the schema; ``errors`` lists ``(path, message)`` pairs."""

    def __init__(self, source: str, errors: list[tuple[str, str]]):
        self.source, self.errors = source, errors
        lines = "\n".join(f"  {path}: {message}" for path, message in errors)
        super().__init__(f"{source}: {len(errors)} error{'s' if len(errors) > 1 else ''} in the scene\n{lines}")


@dataclass(frozen=True)
class Key:
    """One leaf: ``check(value)`` returns ``None`` when the value is allowed, else what is allowed."""

    check: Callable[[Any], str | None]
    doc: str
    default: Any = REQUIRED


@dataclass(frozen=True)
class Table:
    keys: dict[str, Any]
    doc: str
    required: bool = False
    array: bool = False  # an array of tables ([[name]])
    one_of: tuple[str, ...] = field(default=())  # exactly one of these sub-tables (material / calibration)


# -- leaf checks: each returns the allowed-values text when the value is wrong ------------------------


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(low: float = -math.inf, high: float = math.inf, *, open_low: bool = False, open_high: bool = False):
    lo, hi = ("(" if open_low else "["), (")" if open_high else "]")
    text = f"a finite number in {lo}{low:g}, {high:g}{hi}"

    def check(v):
        if not _is_number(v) or not math.isfinite(v):
            return text
        if v < low or v > high or (open_low and v == low) or (open_high and v == high):
            return text
        return None

    return check


def positive(v):
    return number(0.0, open_low=True)(v) and "a finite number > 0"


def integer(low: int, high: int | None = None):
    text = f"an integer >= {low}" + (f" and <= {high}" if high is not None else "")
    return lambda v: None if isinstance(v, int) and not isinstance(v, bool) and v >= low and (high is None or v <= high) else text


def choice(*allowed: str):
    return lambda v: None if v in allowed else "one of " + ", ".join(map(repr, allowed))


def string(v):
    return None if isinstance(v, str) else "a string"


def boolean(v):
    return None if isinstance(v, bool) else "true or false"


def pair(item: Callable[[Any], str | None], what: str):
    return lambda v: None if isinstance(v, list) and len(v) == 2 and all(item(x) is None for x in v) else f"a pair [a, b] of {what}"


def choices_list(*allowed: str):
    text = "a list of names from " + ", ".join(map(repr, allowed))
    return lambda v: None if isinstance(v, list) and all(x in allowed for x in v) and len(set(v)) == len(v) else text


def numbers_list(v):
    return None if isinstance(v, list) and all(_is_number(x) and math.isfinite(x) for x in v) else "a list of finite numbers"


def polyline(v):
    ok = isinstance(v, list) and len(v) >= 2 and all(
        isinstance(p, list) and len(p) == 2 and all(_is_number(c) and math.isfinite(c) for c in p) for p in v
    )
    if not ok:
        return "a list of at least 2 points [x, y] (m)"
    if any(a == b for a, b in zip(v[:-1], v[1:])):
        return "points without repeats (a segment of zero length)"
    return None


def influence(v):
    if v in ("constant", "linear"):
        return None
    return None if v and numbers_list(v) is None else "'constant', 'linear' or a list of polynomial coefficients [c0, c1, ...] of J(q)"


POTENTIALS = ("exponential", "arctan", "rational")
FIELDS = ("damage",)
DIAGNOSTICS = ("crack_length", "max_damage")

SCHEMA = Table(
    doc="a peridax scene",
    keys={
        "name": Key(string, "short name of the scene (used for the default output folder)"),
        "description": Key(string, "one line on what the scene shows", ""),
        "seed": Key(integer(0), "seed of the random state (initial noise)", 0),
        "material": Table(
            doc="the peridynamic material by its parameters",
            keys={
                "potential": Key(choice(*POTENTIALS), "bond potential family f"),
                "fp0": Key(positive, "f'(0), bond stiffness (Pa m^3... see PHYSICS.md)"),
                "finf": Key(positive, "f_inf, limit of f at infinity"),
                "influence": Key(influence, "influence function J(q)", "linear"),
                "horizon": Key(positive, "horizon eps (m)"),
                "density": Key(positive, "density rho (kg/m^3)", 1.0),
            },
        ),
        "calibration": Table(
            doc="the material from measured constants (continuum targets, PHYSICS.md §2)",
            keys={
                "shear_modulus": Key(positive, "G (Pa)"),
                "wave_speed": Key(positive, "c_s (m/s)"),
                "energy_release_rate": Key(positive, "G_c (J/m^2)"),
                "horizon": Key(positive, "horizon eps (m)"),
                "potential": Key(choice(*POTENTIALS), "bond potential family f", "exponential"),
                "influence": Key(influence, "influence function J(q)", "linear"),
            },
        ),
        "grid": Table(
            required=True,
            doc="the body and its boundary",
            keys={
                "shape": Key(pair(integer(4), "integers >= 4"), "nodes (nx, ny)"),
                "size": Key(pair(positive, "numbers > 0"), "side lengths (Lx, Ly) in m; spacing = size / shape", [1.0, 1.0]),
                "boundary": Key(choice("periodic", "dirichlet", "free"), "boundary kind"),
            },
        ),
        "initial": Table(
            doc="initial displacement and velocity",
            keys={
                "cracks": Table(
                    array=True,
                    doc="pre-cracks: a jump across a polyline (peridax.crack_opening)",
                    keys={"points": Key(polyline, "vertices (m); at least one inside the body"), "jump": Key(number(), "jump u+ - u- (m)")},
                ),
                "wave": Table(
                    doc="standing wave A sin(2 pi k1 x / Lx) sin(2 pi k2 y / Ly)",
                    keys={"amplitude": Key(number(), "A (m)"), "modes": Key(pair(integer(1), "integers >= 1"), "(k1, k2)")},
                ),
                "noise": Key(number(0.0), "amplitude of uniform random displacement noise (m), from the seed", 0.0),
            },
        ),
        "loading": Table(
            doc="loads",
            keys={
                "collar": Table(
                    doc="dirichlet collar ramp: +U(t) on one face, -U(t) on the opposite, linear in between",
                    keys={
                        "amplitude": Key(number(), "U at the end of the ramp (m)"),
                        "start": Key(number(), "U at t = 0 (m), in the initial displacement too: a pre-load", 0.0),
                        "ramp": Key(number(0.0), "ramp time (s); U(t) = start + (amplitude - start) min(t / ramp, 1)", 0.0),
                        "faces": Key(choice("y", "x"), "'y': the faces y = 0, y = Ly; 'x': x = 0, x = Lx", "y"),
                    },
                ),
                "body_force": Table(
                    doc="Gaussian body force b = amplitude min(t / ramp, 1) exp(-|x - center|^2 / radius^2)",
                    keys={
                        "amplitude": Key(number(), "peak force per unit area (N/m^3)"),
                        "center": Key(pair(number(), "numbers"), "centre (m)"),
                        "radius": Key(positive, "radius (m)"),
                        "ramp": Key(number(0.0), "ramp time (s)", 0.0),
                    },
                ),
            },
        ),
        "time": Table(
            required=True,
            doc="time stepping",
            keys={
                "dt_fraction": Key(number(0.0, 1.0, open_low=True), "dt as a fraction of model.stable_time_step(), in (0, 1]", 0.5),
                "duration": Key(positive, "simulated time (s)"),
            },
        ),
        "outputs": Table(
            doc="what is saved",
            keys={
                "saves": Key(integer(1, 100000), "number of saves after t = 0 (one chunk of the run each)", 20),
                "fields": Key(choices_list(*FIELDS), "derived fields saved besides u and v", []),
                "diagnostics": Key(choices_list(*DIAGNOSTICS), "scalar time series saved", []),
                "figures": Key(boolean, "draw the figures at the end", True),
                "figure_times": Key(numbers_list, "times (s) of the field snapshots; default: 4 evenly spaced", []),
            },
        ),
    },
    one_of=("material", "calibration"),
)


def validate(scene: dict, source: str) -> dict:
    """Check ``scene`` against :data:`SCHEMA`; return it with defaults filled in, or raise :class:`SceneError`."""
    errors: list[tuple[str, str]] = []
    filled = _walk(scene, SCHEMA, "", errors)
    if not errors:
        _cross_checks(filled, errors)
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
        else:
            out[name] = list(sub.default) if isinstance(sub.default, list) else sub.default
    if spec.one_of:
        present = [k for k in spec.one_of if k in table]
        if len(present) != 1:
            errors.append((" / ".join(spec.one_of), f"exactly one of the tables {', '.join(f'[{k}]' for k in spec.one_of)} is required; got {len(present)}"))
    return out


def _cross_checks(s: dict, errors: list) -> None:
    """Rules that tie keys together (geometry, boundary, time); each names the key it blames."""
    (nx, ny), (lx, ly) = s["grid"]["shape"], s["grid"]["size"]
    hx, hy = lx / nx, ly / ny
    if not math.isclose(hx, hy, rel_tol=1e-9):
        errors.append(("grid.size", f"must give equal spacing in x and y (size / shape); got {hx:g} and {hy:g} m"))
    material = s.get("material") or s.get("calibration")
    eps = material["horizon"]
    where = "material.horizon" if "material" in s else "calibration.horizon"
    if eps < hx:
        errors.append((where, f"must be >= the grid spacing {hx:g} m (m = horizon / spacing >= 1); got {eps:g}"))
    if eps >= min(lx, ly):
        errors.append((where, f"must be smaller than the body's size {min(lx, ly):g} m; got {eps:g}"))
    for i, crack in enumerate(s.get("initial", {}).get("cracks", [])):
        if not any(0 <= x <= lx and 0 <= y <= ly for x, y in crack["points"]):
            errors.append((f"initial.cracks[{i}].points", f"must put at least one vertex inside the body [0, {lx:g}] x [0, {ly:g}]; got {crack['points']}"))
    loading = s.get("loading", {})
    if "collar" in loading and s["grid"]["boundary"] != "dirichlet":
        errors.append(("loading.collar", f"needs grid.boundary = 'dirichlet'; got {s['grid']['boundary']!r}"))
    duration = s["time"]["duration"]
    for t in s.get("outputs", {}).get("figure_times", []):
        if not 0 <= t <= duration:
            errors.append(("outputs.figure_times", f"must lie in [0, time.duration = {duration:g}] s; got {t:g}"))
            break


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) < 60 else text[:57] + "..."


def set_key(scene: dict, dotted: str, value: Any) -> None:
    """Set ``a.b.c = value`` (``a.list.0.c`` indexes arrays of tables), creating tables on the way."""
    node: Any = scene
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if isinstance(node, list) and not _is_value_list(node):
            if not part.isdigit() or int(part) >= len(node):
                raise SceneError("--set", [(dotted, f"{part!r} is not an index of the array {'.'.join(parts[:i])} (0 to {len(node) - 1})")])
            if i == len(parts) - 1:
                raise SceneError("--set", [(dotted, "cannot replace a whole table in an array; set one of its keys")])
            node = node[int(part)]
        elif isinstance(node, dict):
            if i == len(parts) - 1:
                node[part] = value
                return
            node = node.setdefault(part, {})
        else:
            raise SceneError("--set", [(dotted, f"{'.'.join(parts[:i])} is a value, not a table")])


def dumps(scene: dict) -> str:
    """TOML text of a validated scene; ``tomllib.loads(dumps(s)) == s`` (floats by ``repr``, exact)."""
    lines = [f"{k} = {_value(v)}" for k, v in scene.items() if not isinstance(v, (dict, list)) or _is_value_list(v)]
    _tables(scene, "", lines)
    return "\n".join(lines) + "\n"


def _tables(table: dict, prefix: str, lines: list) -> None:
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            lines += ["", f"[{name}]"] + [f"{kk} = {_value(vv)}" for kk, vv in v.items() if not isinstance(vv, (dict, list)) or _is_value_list(vv)]
            _tables(v, name + ".", lines)
        elif isinstance(v, list) and v and not _is_value_list(v):
            for item in v:
                lines += ["", f"[[{name}]]"] + [f"{kk} = {_value(vv)}" for kk, vv in item.items()]


def _is_value_list(v) -> bool:
    return isinstance(v, list) and not any(isinstance(x, dict) for x in v)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_value(x) for x in v) + "]"
