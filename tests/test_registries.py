"""One registry per concept: every consumer (scene schema, Python API, CLI, run diagnostics) accepts exactly its names."""

import argparse
import re

import jax.numpy as jnp
import pytest

import peridax as pdx
from peridax import cli
from peridax import scene as _scene
from peridax.calibration._targets import influence_of, potential_class
from peridax.fracture._saves import SAVED, SAVED_FIELDS, SAVED_SERIES
from peridax.model import BOUNDARIES, INFLUENCES, POTENTIALS, QUADRATURES
from peridax.scene import SceneError
from peridax.scene import _fields as scene_fields

SCENE = """
name = "registry"
quadrature = "partial_area"
[material]
potential = "exponential"
fp0 = 1.0
finf = 0.05
influence = "linear"
horizon = 0.25
[grid]
shape = [8, 8]
boundary = "periodic"
[time]
duration = 1.0
[outputs]
fields = []
diagnostics = []
"""


def _scene_with(old: str, new: str) -> dict:
    """The filled data of ``SCENE`` with ``old`` replaced by ``new`` (raises :class:`SceneError` when refused)."""
    assert old in SCENE, old
    return _scene.parse(SCENE.replace(old, new, 1), "registry.toml").data


def _refused(call, *args) -> str | None:
    """The message of the ``ValueError`` / ``SceneError`` ``call(*args)`` raises, ``None`` when it accepts."""
    try:
        call(*args)
    except (ValueError, SceneError) as e:
        return str(e)
    return None


def _cli_choices(option: str) -> list[str]:
    """The ``choices`` of ``option`` of ``peridax calibrate``."""
    commands = next(a for a in cli._parser()._actions if isinstance(a, argparse._SubParsersAction))
    return list(next(a.choices for a in commands.choices["calibrate"]._actions if option in a.option_strings))


# registered names, plus names near them that no consumer may take (a case variant, an unknown family)
POTENTIAL_NAMES = [*POTENTIALS, "Arctan", "gaussian"]
INFLUENCE_NAMES = [*INFLUENCES, "Linear", "quadratic"]


def test_the_cli_lists_exactly_the_registered_names():
    assert sorted(_cli_choices("--potential")) == sorted(POTENTIALS)
    assert sorted(_cli_choices("--influence")) == sorted(INFLUENCES)
    assert list(_cli_choices("--quadrature")) == list(QUADRATURES)


@pytest.mark.parametrize("name", POTENTIAL_NAMES)
def test_scene_and_calibrate_accept_exactly_the_registered_potentials(name):
    """Both refuse a name outside the registry naming every registered one; a scene's material is of that family."""
    in_material = _refused(_scene_with, 'potential = "exponential"', f'potential = "{name}"')
    by_calibrate = _refused(potential_class, name)
    assert (in_material is None) == (by_calibrate is None) == (name in POTENTIALS)
    if name in POTENTIALS:
        data = _scene_with('potential = "exponential"', f'potential = "{name}"')
        assert type(scene_fields.material(data).potential) is POTENTIALS[name] is potential_class(name)
    else:
        for message in (in_material, by_calibrate):
            assert message is not None and all(repr(n) in message for n in POTENTIALS), message


@pytest.mark.parametrize("name", INFLUENCE_NAMES)
def test_scene_and_calibrate_accept_exactly_the_registered_influences(name):
    in_material = _refused(_scene_with, 'influence = "linear"', f'influence = "{name}"')
    by_calibrate = _refused(influence_of, name)
    assert (in_material is None) == (by_calibrate is None) == (name in INFLUENCES)
    if name in INFLUENCES:
        data = _scene_with('influence = "linear"', f'influence = "{name}"')
        assert type(scene_fields.material(data).influence) is INFLUENCES[name] is type(influence_of(name))
    else:
        for message in (in_material, by_calibrate):
            assert message is not None and all(repr(n) in message for n in INFLUENCES), message


@pytest.mark.parametrize("name", [*QUADRATURES, "midpoint"])
def test_scene_and_model_accept_exactly_the_registered_quadratures(name):
    material = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=0.25)
    grid = pdx.Grid((8, 8), 1 / 8, "periodic")
    in_scene = _refused(_scene_with, 'quadrature = "partial_area"', f'quadrature = "{name}"')
    by_model = _refused(pdx.Model, material, grid, name)
    assert (in_scene is None) == (by_model is None) == (name in QUADRATURES)
    if name not in QUADRATURES:
        for message in (in_scene, by_model):
            assert message is not None and all(repr(q) in message for q in QUADRATURES), message


def test_the_schema_allows_exactly_the_diagnostics_a_run_computes():
    """``outputs.fields`` takes the field entries, ``outputs.diagnostics`` the scalar ones, and nothing else."""
    assert set(SAVED) == set(SAVED_FIELDS) | set(SAVED_SERIES) and not set(SAVED_FIELDS) & set(SAVED_SERIES)
    every = _scene_with("fields = []\ndiagnostics = []", f"fields = {list(SAVED_FIELDS)}\ndiagnostics = {list(SAVED_SERIES)}")
    assert every["outputs"]["fields"] == list(SAVED_FIELDS) and every["outputs"]["diagnostics"] == list(SAVED_SERIES)
    for key, wrong in (("fields", next(iter(SAVED_SERIES))), ("diagnostics", next(iter(SAVED_FIELDS))), ("fields", "strain")):
        message = _refused(_scene_with, f"{key} = []", f'{key} = ["{wrong}"]')
        allowed = SAVED_FIELDS if key == "fields" else SAVED_SERIES
        assert message is not None and f"outputs.{key}" in message and all(repr(n) in message for n in allowed), message


def test_saved_fields_are_fields_and_saved_series_are_scalars():
    """What the CLI writes to ``/fields`` is ``(nx, ny)``, to ``/diagnostics`` one number per save."""
    setup = _scene.parse(SCENE, "registry.toml").build()
    u = 0.1 * jnp.sin(2 * jnp.pi * setup.model.grid.coordinates()[..., 0])
    for name, f in SAVED_FIELDS.items():
        assert f(setup.model, u).shape == setup.model.grid.shape, name
    for name, f in SAVED_SERIES.items():
        assert f(setup.model, u).shape == (), name


NOTCH_MODEL = (pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=0.25), pdx.Grid((8, 8), 1 / 8, "periodic"))
# Inside the body [0, 1]^2 only for t in (0.5, 0.505) of its one segment: between samples at t = k / 64.
LONG_NOTCH = [[-100.0, 0.5], [100.0, 0.5]]


def _notched_model(line: list):
    return pdx.Model(*NOTCH_MODEL, "partial_area", notch=line)


def _notched_scene(line: list) -> dict:
    return _scene_with('name = "registry"', f'name = "registry"\nnotch = [{line}]')


def test_a_notch_the_model_cuts_is_a_notch_the_scene_takes():
    assert bool(jnp.any(~_notched_model(LONG_NOTCH).bonds.intact))
    assert _notched_scene(LONG_NOTCH)["notch"] == [LONG_NOTCH]


@pytest.mark.parametrize(
    "line",
    [[[0.1, 0.5]], [[0.1, 0.5], [0.1, 0.5], [0.6, 0.5]], [[0.1, 0.5], [float("nan"), 0.5]], [[2.0, 0.5], [3.0, 0.5]]],
    ids=["one point", "repeated vertex", "nan", "outside"],
)
def test_scene_and_model_refuse_a_bad_notch_with_one_message(line):
    """The one polyline parser: the Model's message on its ``notch`` is the scene's on ``notch`` item 0 (or ``notch[0]``)."""
    if any(c != c for p in line for c in p):  # TOML spells NaN nan
        in_scene = _refused(
            _scene.parse, SCENE.replace('name = "registry"', 'name = "registry"\nnotch = [[[0.1, 0.5], [nan, 0.5]]]'), "r"
        )
    else:
        in_scene = _refused(_notched_scene, line)
    by_model = _refused(_notched_model, line)
    assert in_scene is not None and by_model is not None
    said = re.fullmatch(r"notch must (.*); got .*", by_model)
    assert said is not None, by_model
    assert re.search(
        rf"(notch\[0\]: must|notch: must be a list of .* \(item 0 must) {re.escape(said.group(1))}\)?; got", in_scene
    ), (in_scene, by_model)


def test_every_memory_check_refuses_just_past_its_estimate_in_one_wording():
    """Model, run and sweep: accepted at the estimate, refused one byte below it, each saying what, how much and what to do."""
    from peridax.batch._memory import check_sweep_memory, sweep_memory
    from peridax.model import _memory

    model = _notched_model(LONG_NOTCH)
    grid, k, pad = model.grid, len(model.offsets), model.pad
    checks = [
        (_memory.model_memory(grid, k, pad, cut=True), lambda m: _memory.check_model_memory(grid, k, pad, cut=True, memory=m)),
        (_memory.run_memory(grid, 8, 10, 2), lambda m: _memory.check_run_memory(grid, 8, 10, 2, memory=m)),
        (sweep_memory(model, 4, steps=20).total, lambda m: check_sweep_memory(model, 4, steps=20, memory=m)),
    ]
    for need, check in checks:
        check(need)
        message = _refused(check, need - 1)
        assert message is not None
        assert re.fullmatch(rf".+ needs about {re.escape(_memory.size_text(need))}.*, more than .+ MiB; use .+", message), message


def test_save_kinds_and_their_fields_are_one_table():
    """The save kinds simulate takes are the table's keys; the sweep's estimate keeps that many (nx, ny) fields per save."""
    from peridax.batch._memory import sweep_memory
    from peridax.batch._sharding import DECOMPOSED_SAVES
    from peridax.integrate._stepper import FIELDS_PER_SAVE, SAVES

    assert SAVES == tuple(FIELDS_PER_SAVE) and set(DECOMPOSED_SAVES) <= set(SAVES)
    model = _notched_model(LONG_NOTCH)
    field = model.grid.shape[0] * model.grid.shape[1] * 8
    saves = {kind: sweep_memory(model, 1, steps=10, save=kind, dtype=jnp.float64).saves for kind in ("u", "uv", "norm")}
    assert saves["uv"] - saves["u"] == 11 * field * (FIELDS_PER_SAVE["uv"] - FIELDS_PER_SAVE["u"])
    assert saves["u"] - saves["norm"] == 11 * (field * FIELDS_PER_SAVE["u"] - 8)  # a norm save is one float64


@pytest.mark.parametrize("name", [*BOUNDARIES, "clamped"])
def test_scene_and_grid_accept_exactly_the_registered_boundaries(name):
    in_scene = _refused(_scene_with, 'boundary = "periodic"', f'boundary = "{name}"')
    by_grid = _refused(pdx.Grid, (8, 8), 1 / 8, name)
    assert (in_scene is None) == (by_grid is None) == (name in BOUNDARIES)
    if name not in BOUNDARIES:
        for message in (in_scene, by_grid):
            assert message is not None and all(repr(b) in message for b in BOUNDARIES), message
