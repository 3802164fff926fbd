"""Scene files: schema validation (table of wrong scenes), overrides, TOML round trip, what a scene builds."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax import _scene, io
from peridax._scene import tomllib
from peridax._schema import SceneError, dumps

SMALL = """
name = "small"
[material]
potential = "exponential"
fp0 = 1.0
finf = 0.05
horizon = 0.125
[grid]
shape = [24, 24]
boundary = "dirichlet"
[[initial.cracks]]
points = [[-0.1, 0.5], [0.4, 0.5]]
jump = 0.1
[loading.collar]
amplitude = 0.1
start = 0.02
ramp = 0.5
[time]
duration = 1.0
[outputs]
saves = 4
"""


def _with(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (scene text, dotted key the message must name, words the message must contain)
BAD = [
    (_with(SMALL, "shape = [24, 24]", "shape = [24]"), "grid.shape", "pair"),
    (_with(SMALL, "shape = [24, 24]", "shape = [1, 24]"), "grid.shape", "integers >= 2"),
    (_with(SMALL, "shape = [24, 24]", 'shape = "24x24"'), "grid.shape", "'24x24'"),
    (_with(SMALL, 'boundary = "dirichlet"', 'boundary = "dirichlett"'), "grid.boundary", "'periodic', 'dirichlet', 'free'"),
    (_with(SMALL, 'potential = "exponential"', 'potential = "gaussian"'), "material.potential", "'arctan'"),
    (_with(SMALL, "fp0 = 1.0", "fp0 = -1.0"), "material.fp0", "> 0"),
    (_with(SMALL, "fp0 = 1.0", 'fp0 = "one"'), "material.fp0", "> 0"),
    (_with(SMALL, "horizon = 0.125", "horizon = 0.0"), "material.horizon", "> 0"),
    (_with(SMALL, "horizon = 0.125", "horizon = 0.01"), "material.horizon", "grid spacing"),
    (_with(SMALL, "horizon = 0.125", "horizon = 2.0"), "material.horizon", "smaller than the body"),
    (_with(SMALL, "horizon = 0.125", "horizon = 0.125\ndensity = true"), "material.density", "> 0"),
    (_with(SMALL, "duration = 1.0", "duration = 1.0\ndt_fraction = 1.5"), "time.dt_fraction", "(0, 1]"),
    (_with(SMALL, "duration = 1.0", "dt_fraction = 0.5"), "time.duration", "missing required key"),
    (SMALL.replace('[grid]\nshape = [24, 24]\nboundary = "dirichlet"\n', ""), "grid", "missing required table"),
    (_with(SMALL, "shape = [24, 24]", "shap = [24, 24]"), "grid.shap", "did you mean 'shape'"),
    (_with(SMALL, "[outputs]", "[outptus]"), "outptus", "did you mean 'outputs'"),
    (_with(SMALL, "[grid]", "[calibration]\nshear_modulus = 1.0\nwave_speed = 1.0\nenergy_release_rate = 0.1\nhorizon = 0.125\n[grid]"), "material / calibration", "exactly one"),
    (_with(SMALL, 'potential = "exponential"\nfp0 = 1.0\nfinf = 0.05\nhorizon = 0.125\n', "").replace("[material]\n", ""), "material / calibration", "exactly one"),
    (_with(SMALL, "points = [[-0.1, 0.5], [0.4, 0.5]]", "points = [[1.5, 0.5], [2.0, 0.5]]"), "initial.cracks[0].points", "inside the body"),
    (_with(SMALL, "points = [[-0.1, 0.5], [0.4, 0.5]]", "points = [[0.1, 0.5]]"), "initial.cracks[0].points", "at least 2 points"),
    (_with(SMALL, "points = [[-0.1, 0.5], [0.4, 0.5]]", "points = [[0.1, 0.5], [0.1, 0.5]]"), "initial.cracks[0].points", "zero length"),
    (_with(SMALL, "jump = 0.1", "jump = 0.1\nopening = 0.1"), "initial.cracks[0].opening", "unknown key"),
    (_with(SMALL, 'boundary = "dirichlet"', 'boundary = "periodic"'), "loading.collar", "needs grid.boundary = 'dirichlet'"),
    (_with(SMALL, "saves = 4", 'saves = 4\nfields = ["stress"]'), "outputs.fields", "'damage'"),
    (_with(SMALL, "saves = 4", "saves = 0"), "outputs.saves", "integer >= 1"),
    (_with(SMALL, "saves = 4", 'saves = 4\nfigures = "yes"'), "outputs.figures", "true or false"),
    (_with(SMALL, "saves = 4", "saves = 4\nfigure_times = [0.5, 3.0]"), "outputs.figure_times", "[0, time.duration"),
    (_with(SMALL, 'name = "small"', 'name = "small"\nseed = -1'), "seed", "integer >= 0"),
    (_with(SMALL, "shape = [24, 24]", "shape = [24, 24]\nsize = [1.0, 2.0]"), "grid.size", "equal spacing"),
    (_with(SMALL, "[time]", "[loading.body_force]\namplitude = 1.0\ncenter = [0.5, 0.5]\n[time]"), "loading.body_force.radius", "missing required key"),
    (_with(SMALL, "[[initial.cracks]]", "[initial.cracks]"), "initial.cracks", "array of tables"),
    (_with(SMALL, "ramp = 0.5", "ramp = -0.5"), "loading.collar.ramp", "[0, inf]"),
    (_with(SMALL, "fp0 = 1.0", "fp0 = 1.0 1.0"), "(TOML syntax)", "line"),
]


def test_bad_scene_table_is_large_enough():
    assert len(BAD) >= 20


@pytest.mark.parametrize("text, key, words", BAD, ids=[b[1] + ":" + b[2][:12] for b in BAD])
def test_bad_scene_names_key_and_allowed_values(text, key, words):
    with pytest.raises(SceneError) as info:
        _scene.parse(text, "bad.toml")
    message = str(info.value)
    assert message.startswith("bad.toml: "), message
    assert f"  {key}: " in message, message
    assert words in message, message


def test_all_errors_reported_at_once():
    text = _with(_with(SMALL, "fp0 = 1.0", "fp0 = -1.0"), "saves = 4", "saves = 0")
    with pytest.raises(SceneError) as info:
        _scene.parse(text, "bad.toml")
    assert {k for k, _ in info.value.errors} == {"material.fp0", "outputs.saves"}


@pytest.mark.parametrize(
    "override, key, words",
    [("grid.shape.x=3", "grid.shape.x", "is a value"), ("time.durationn=2", "time.durationn", "did you mean 'duration'"), ("nonsense", "nonsense", "key=value")],
)
def test_bad_overrides(override, key, words):
    with pytest.raises(SceneError) as info:
        _scene.parse(SMALL, "small.toml", (override,))
    assert any(k == key and words in m for k, m in info.value.errors), info.value


def test_overrides_parse_toml_values_and_bare_words():
    s = _scene.parse(SMALL, "small.toml", ("grid.shape=[32, 32]", "material.potential=arctan", "initial.cracks.0.jump=0.2", "outputs.figures=false"))
    assert s.data["grid"]["shape"] == [32, 32] and s.data["material"]["potential"] == "arctan"
    assert s.data["initial"]["cracks"][0]["jump"] == 0.2 and s.data["outputs"]["figures"] is False


@pytest.mark.parametrize("name", io.embedded_scenes())
def test_embedded_scenes_validate_build_and_round_trip(name):
    scene = _scene.load(name)
    assert tomllib.loads(scene.text) == scene.data  # what a results file stores reloads to the same scene
    assert _scene.parse(scene.text, "again").data == scene.data
    setup = _scene.build(scene)
    stable = float(setup.model.stable_time_step())
    t = scene.data["time"]
    assert setup.dt <= t["dt_fraction"] * stable * (1 + 1e-12)
    assert math.isclose(setup.dt * setup.steps, t["duration"], rel_tol=1e-12)
    assert bool(jnp.all(jnp.isfinite(setup.u0)))


def test_three_embedded_scenes_default_first():
    assert {"mode3_edge_crack", "standing_wave", "nucleation"} <= set(io.embedded_scenes())
    assert _scene.load(None).name == "mode3_edge_crack"


def test_collar_continues_the_initial_field():
    """g(0, x) on the body's nodes is u0 (pre-cracks and pre-load): no jump at the collar at t = 0."""
    setup = _scene.build(_scene.load(None, ("grid.shape=[32,32]", "material.horizon=0.09375")))
    g0 = setup.boundary_displacement(jnp.asarray(0.0), setup.model.grid.coordinates())
    np.testing.assert_allclose(g0, setup.u0, rtol=0, atol=1e-12)


def test_calibration_block_hits_the_targets():
    text = _with(_with(SMALL, "[material]\npotential", "[calibration]\npotential"), "fp0 = 1.0\nfinf = 0.05\n", "shear_modulus = 2.5\nwave_speed = 0.5\nenergy_release_rate = 0.03\n")
    m = _scene.build(_scene.parse(text, "cal.toml")).model.material
    np.testing.assert_allclose([m.shear_modulus, m.wave_speed, m.energy_release_rate], [2.5, 0.5, 0.03], rtol=1e-14)


def test_dumps_quotes_strings_and_keeps_floats_exact():
    data = {"name": 'a "b" \\ c', "x": 0.1 + 0.2, "t": {"k": [1, 2.5e-17], "flag": True}}
    assert tomllib.loads(dumps(data)) == data


def test_scene_file_not_found_lists_embedded():
    with pytest.raises(SceneError, match="neither an embedded scene .*mode3_edge_crack"):
        _scene.load("/nonexistent/scene.toml")


def test_public_names():
    assert pdx.load_scene is _scene.load and pdx.build_scene is _scene.build and pdx.SceneError is SceneError
