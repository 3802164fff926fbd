"""One table of units: dimensionally consistent, and the one the scene schema, the CLI and the run header show."""

import argparse
import contextlib
import inspect
import io as _io
import re
from fractions import Fraction

import pytest

from peridax import _units
from peridax.cli import _calibrate, _execute
from peridax.cli import _parser as cli_parser
from peridax.scene import _schema
from peridax.scene import parse as parse_scene
from peridax.scene._values import Key, Table

# SI base exponents (kg, m, s) of the symbols the table uses
_BASE = {"kg": (1, 0, 0), "m": (0, 1, 0), "s": (0, 0, 1), "N": (1, 1, -2), "Pa": (1, -1, -2), "J": (1, 2, -2), "1": (0, 0, 0)}


def dims(text: str) -> tuple[Fraction, ...]:
    """Exponents (kg, m, s) of a unit string such as ``"J/m^2"``, ``"Pa m"``, ``"kg/m^3"``."""
    total = [Fraction(0)] * 3
    for sign, part in zip((1, -1), (text.split("/", 1) + [""])[:2]):
        for factor in part.split():
            symbol, _, power = factor.partition("^")
            for i, e in enumerate(_BASE[symbol]):
                total[i] += sign * e * Fraction(power or 1)
    return tuple(total)


def d(name: str) -> tuple[Fraction, ...]:
    return dims(_units.unit(name))


def times(*parts: tuple[Fraction, ...], power: int = 1) -> tuple[Fraction, ...]:
    return tuple(sum(p[i] for p in parts) * power for i in range(3))


def inverse(a):
    return times(a, power=-1)


METRE, SECOND = dims("m"), dims("s")


def test_the_table_is_dimensionally_consistent():
    """Each identity of the model, in exponents of (kg, m, s): G = 2 pi f'(0) M_2, G_c = 4 f_inf M_2, c_s^2 = G / rho, ..."""
    assert d("fp0") == d("shear_modulus")  # G = 2 pi f'(0) M_2, M_2 dimensionless
    assert d("finf") == d("energy_release_rate")  # G_c = 4 f_inf M_2
    assert d("finf") == times(d("fp0"), METRE)  # f'(0) = df/ds, s = eta^2 / r in m
    assert times(d("wave_speed"), power=2) == times(d("shear_modulus"), inverse(d("density")))
    assert d("body_force_amplitude") == times(d("density"), d("u"), inverse(SECOND), inverse(SECOND))  # rho u_tt = b
    energy = d("kinetic")  # per unit thickness: an area integral of an energy density
    assert energy == times(d("density"), d("v"), d("v"), METRE, METRE)
    assert d("potential_energy") == energy == times(d("finf"), METRE, power=1)  # int int J f / eps^3: f m^4 / m^3
    assert d("work") == times(d("body_force_amplitude"), d("u"), METRE, METRE) == energy
    assert times(d("energy_release_rate"), d("crack_length")) == energy  # G_c times a crack length
    assert d("v") == times(d("u"), inverse(d("t")))
    for name in ("dt", "stable_time_step", "duration", "ramp", "figure_times"):
        assert d(name) == SECOND, name
    for name in ("horizon", "spacing", "size", "position", "radius", "jump", "collar_amplitude", "max_displacement"):
        assert d(name) == METRE, name


# scene keys that carry a physical unit -> the quantity of the table they take their units from
SCENE_UNITS = {
    "notch": "position",
    "mask.rectangles": "position",
    "mask.disks": "position",
    "mask.polygons": "position",
    "health.max_displacement": "max_displacement",
    "material.fp0": "fp0",
    "material.finf": "finf",
    "material.horizon": "horizon",
    "material.density": "density",
    "calibration.shear_modulus": "shear_modulus",
    "calibration.wave_speed": "wave_speed",
    "calibration.energy_release_rate": "energy_release_rate",
    "calibration.horizon": "horizon",
    "grid.size": "size",
    "initial.cracks.points": "position",
    "initial.cracks.jump": "jump",
    "initial.wave.amplitude": "wave_amplitude",
    "initial.noise": "noise",
    "loading.collar.amplitude": "collar_amplitude",
    "loading.collar.start": "collar_amplitude",
    "loading.collar.ramp": "ramp",
    "loading.body_force.amplitude": "body_force_amplitude",
    "loading.body_force.center": "position",
    "loading.body_force.radius": "radius",
    "loading.body_force.ramp": "ramp",
    "time.duration": "duration",
    "outputs.figure_times": "figure_times",
}


def _keys(table: Table, path: str = ""):
    for name, sub in table.keys.items():
        where = f"{path}.{name}" if path else name
        if isinstance(sub, Table):
            yield from _keys(sub, where)
        else:
            assert isinstance(sub, Key)
            yield where, sub.doc


@pytest.mark.parametrize("path", sorted(SCENE_UNITS))
def test_each_scene_key_with_a_unit_shows_the_table_units(path):
    docs = dict(_keys(_schema.SCHEMA))
    assert docs[path].endswith(f" ({_units.unit(SCENE_UNITS[path])})"), docs[path]


# a unit written by hand: "(m)", "(Pa)", "in m;", "{x:g} m", "kg/m^3", "m/s", "J/m^2", "N/m^3"
LITERAL = re.compile(r"[ (](kg|J|N)/m\b|\bm/s\b|\bPa\b| \((m|s|Pa)\)| in (m|s)[;,)]|\} (m|s)\b")


@pytest.mark.parametrize("source", [_schema, _calibrate, _execute.print_header], ids=["schema", "calibrate", "header"])
def test_no_literal_unit_strings(source):
    text = inspect.getsource(source)
    assert not [line for line in text.splitlines() if LITERAL.search(line)]


def test_the_literal_pattern_catches_hand_written_units():
    for line in ('"horizon eps (m)"', "density 1 kg/m^3", "c_s (m/s)", "G (Pa)", "sizes in m;", "{x:g} s;"):
        assert LITERAL.search(line), line
    for line in ("notch polyline(s), parameters", "in s else", "(the scene file's)"):
        assert not LITERAL.search(line), line


CLI_UNITS = {
    "--shear-modulus": "shear_modulus",
    "--wave-speed": "wave_speed",
    "--energy-release-rate": "energy_release_rate",
    "--horizon": "horizon",
    "--density": "density",
    "--spacing": "spacing",
}


def test_each_calibrate_number_option_shows_the_table_units():
    sub = next(a for a in cli_parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = {o: a for a in sub.choices["calibrate"]._actions for o in a.option_strings}
    assert set(CLI_UNITS) == set(_calibrate._CALIBRATE_NUMBERS)
    for option, name in CLI_UNITS.items():
        assert f"{_units.unit(name)})" in options[option].help, (option, options[option].help)


SCENE = """
name = "units"
[material]
potential = "exponential"
fp0 = 2.0
finf = 0.01
horizon = 0.25
density = 3.0
[grid]
shape = [8, 8]
boundary = "periodic"
[time]
duration = 0.01
[outputs]
saves = 1
figures = false
"""

HEADER = {
    "fp0": "f'(0) =",
    "finf": "f_inf =",
    "horizon": "horizon",
    "density": "density",
    "shear_modulus": "G =",
    "wave_speed": "c_s =",
    "energy_release_rate": "G_c =",
    "spacing": "spacing",
    "stable_time_step": "stable step",
    "dt": "dt =",
}


def test_the_run_header_shows_the_table_units(tmp_path):
    out = _io.StringIO()
    with contextlib.redirect_stdout(out):
        _execute.print_header(parse_scene(SCENE, "units.toml").build(), tmp_path)
    text = out.getvalue()
    for name, label in HEADER.items():
        number = r"[-+0-9.e]+"
        assert re.search(rf"{re.escape(label)} {number} {re.escape(_units.unit(name))}\b", text), (name, text)
