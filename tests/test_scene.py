"""Scene files: schema validation (table of wrong scenes), overrides, TOML round trip, what a scene builds."""

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import peridax as pdx
from peridax import scene as _scene
from peridax.scene import SceneError, dumps, tomllib

POINTS = "points = [[-0.1, 0.5], [0.4, 0.5]]"  # the crack of SMALL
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


def _small(old: str, new: str) -> str:
    """``SMALL`` with its first ``old`` replaced by ``new``."""
    return _with(SMALL, old, new)


# (text of SMALL, its replacement, dotted key the message must name, words the message must contain)
EDITS = [
    ("shape = [24, 24]", "shape = [24]", "grid.shape", "pair"),
    ("shape = [24, 24]", "shape = [1, 24]", "grid.shape", "integers >= 2"),
    ("shape = [24, 24]", 'shape = "24x24"', "grid.shape", "'24x24'"),
    ('boundary = "dirichlet"', 'boundary = "dirichlett"', "grid.boundary", "'periodic', 'dirichlet', 'free'"),
    ('potential = "exponential"', 'potential = "gaussian"', "material.potential", "'arctan'"),
    ("fp0 = 1.0", "fp0 = -1.0", "material.fp0", "> 0"),
    ("fp0 = 1.0", 'fp0 = "one"', "material.fp0", "> 0"),
    ("horizon = 0.125", "horizon = 0.0", "material.horizon", "> 0"),
    ("horizon = 0.125", "horizon = 0.01", "material.horizon", "grid spacing"),
    ("horizon = 0.125", "horizon = 2.0", "material.horizon", "smaller than the body"),
    ("horizon = 0.125", "horizon = 0.125\ndensity = true", "material.density", "> 0"),
    ("duration = 1.0", "duration = 1.0\ndt_fraction = 1.5", "time.dt_fraction", "(0, 1]"),
    ("duration = 1.0", "dt_fraction = 0.5", "time.duration", "missing required key"),
    ("shape = [24, 24]", "shap = [24, 24]", "grid.shap", "did you mean 'shape'"),
    ("[outputs]", "[outptus]", "outptus", "did you mean 'outputs'"),
    (POINTS, "points = [[1.5, 0.5], [2.0, 0.5]]", "initial.cracks[0].points", "inside the body"),
    (POINTS, "points = [[0.1, 0.5]]", "initial.cracks[0].points", "n >= 2 vertices [x, y]"),
    (POINTS, "points = [[0.1, 0.5], [0.1, 0.5]]", "initial.cracks[0].points", "zero length"),
    ("jump = 0.1", "jump = 0.1\nopening = 0.1", "initial.cracks[0].opening", "unknown key"),
    ('boundary = "dirichlet"', 'boundary = "periodic"', "loading.collar", "needs grid.boundary = 'dirichlet'"),
    ("saves = 4", 'saves = 4\nfields = ["stress"]', "outputs.fields", "'damage'"),
    ("saves = 4", "saves = 0", "outputs.saves", "integer >= 1"),
    ("saves = 4", 'saves = 4\nfigures = "yes"', "outputs.figures", "true or false"),
    ("saves = 4", "saves = 4\nfigure_times = [0.5, 3.0]", "outputs.figure_times", "[0, time.duration"),
    ('name = "small"', 'name = "small"\nseed = -1', "seed", "integer >= 0"),
    ("shape = [24, 24]", "shape = [24, 24]\nsize = [1.0, 2.0]", "grid.size", "equal spacing"),
    ("[[initial.cracks]]", "[initial.cracks]", "initial.cracks", "array of tables"),
    ("ramp = 0.5", "ramp = -0.5", "loading.collar.ramp", "[0, inf]"),
    ("fp0 = 1.0", "fp0 = 1.0 1.0", "(TOML syntax)", "line"),
    ('name = "small"', 'name = "small"\nquadrature = "partial"', "quadrature", "'partial_area_compatible'"),
    ('name = "small"', 'name = "small"\nirreversible = 1', "irreversible", "true or false"),
    ('name = "small"', 'name = "small"\nnotch = [[0.1, 0.5], [0.4, 0.5]]', "notch", "list of polylines"),
    ('name = "small"', 'name = "small"\nnotch = [[[2.0, 0.5], [3.0, 0.5]]]', "notch[0]", "must cross the body"),
    ("[time]", "[mask]\ndisks = [[0.5, 0.5, -0.1]]\n[time]", "mask.disks", "r > 0"),
    ("[time]", "[mask]\nrectangles = [[0.5, 0.5, 0.4, 0.6]]\n[time]", "mask.rectangles", "x0 < x1"),
    ("[time]", "[mask]\npolygons = [[[0.1, 0.1], [0.2, 0.2]]]\n[time]", "mask.polygons", "at least 3 vertices"),
    ("[time]", '[mask]\nfile = "body.txt"\n[time]', "mask.file", ".npy"),
    ("[time]", '[mask]\nfile = "/nonexistent/body.npy"\n[time]', "mask.file", "readable .npy"),
    ("[time]", "[mask]\nhole = [0.5, 0.5]\n[time]", "mask.hole", "known keys here"),
    ("[time]", "[health]\nmax_energy_residual = 0.0\n[time]", "health.max_energy_residual", "> 0"),
    ("[time]", "[health]\nmax_displacment = 1.0\n[time]", "health.max_displacment", "did you mean 'max_displacement'"),
    (
        "[grid]",
        "[calibration]\nshear_modulus = 1.0\nwave_speed = 1.0\nenergy_release_rate = 0.1\nhorizon = 0.125\n[grid]",
        "material / calibration",
        "exactly one",
    ),
    (
        "[time]",
        "[loading.body_force]\namplitude = 1.0\ncenter = [0.5, 0.5]\n[time]",
        "loading.body_force.radius",
        "missing required key",
    ),
    (
        "[time]",
        "[loading.body_force]\namplitude = 1.0\ncenter = [0.5]\nradius = 0.1\n[time]",
        "loading.body_force.center",
        "pair",
    ),
]
# (scene text, dotted key, words) of every wrong scene: the edits of SMALL, then the others
BAD = [(_small(old, new), key, words) for old, new, key, words in EDITS] + [
    (SMALL.replace('[grid]\nshape = [24, 24]\nboundary = "dirichlet"\n', ""), "grid", "missing required table"),
    (
        _small('potential = "exponential"\nfp0 = 1.0\nfinf = 0.05\nhorizon = 0.125\n', "").replace("[material]\n", ""),
        "material / calibration",
        "exactly one",
    ),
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
    [
        ("grid.shape.x=3", "grid.shape.x", "is a value"),
        ("time.durationn=2", "time.durationn", "did you mean 'duration'"),
        ("nonsense", "nonsense", "key=value"),
    ],
)
def test_bad_overrides(override, key, words):
    with pytest.raises(SceneError) as info:
        _scene.parse(SMALL, "small.toml", (override,))
    assert any(k == key and words in m for k, m in info.value.errors), info.value


def test_overrides_parse_toml_values_and_bare_words():
    s = _scene.parse(
        SMALL,
        "small.toml",
        ("grid.shape=[32, 32]", "material.potential=arctan", "initial.cracks.0.jump=0.2", "outputs.figures=false"),
    )
    assert s.data["grid"]["shape"] == [32, 32] and s.data["material"]["potential"] == "arctan"
    assert s.data["initial"]["cracks"][0]["jump"] == 0.2 and s.data["outputs"]["figures"] is False


@pytest.mark.parametrize("name", _scene.embedded_scenes())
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
    assert {"mode3_edge_crack", "standing_wave", "nucleation"} <= set(_scene.embedded_scenes())
    assert _scene.load(None).name == "mode3_edge_crack"


def test_collar_continues_the_initial_field():
    """g(0, x) on the body's nodes is u0 (pre-cracks and pre-load): no jump at the collar at t = 0."""
    setup = _scene.build(_scene.parse(SMALL, "small.toml", ("grid.shape=[32,32]",)))
    g0 = setup.boundary_displacement(jnp.asarray(0.0), setup.model.grid.coordinates())
    assert float(jnp.abs(setup.u0).max()) > 0.01  # pre-crack and pre-load
    np.testing.assert_allclose(g0, setup.u0, rtol=0, atol=1e-12)


def test_collar_opens_the_notch_mouth():
    """A notch through the side face x = 0 at y = 1/2 splits the collar there: U sign(y - 1/2); elsewhere U clip(2y - 1)."""
    setup = _scene.build(_scene.load(None, ("grid.shape=[32,32]", "material.horizon=0.09375")))
    x = np.asarray(setup.model.collar_coordinates())
    g = np.asarray(setup.boundary_displacement(jnp.asarray(0.5), jnp.asarray(x)))
    U = 0.2 * 0.5  # amplitude 0.2 m, ramp 1 s
    X, Y = x[..., 0], x[..., 1]
    expected = U * np.where(X < 0, np.sign(Y - 0.5), np.clip(2 * Y - 1, -1, 1))
    np.testing.assert_allclose(g, expected, rtol=0, atol=1e-15)
    assert setup.model.quadrature == "partial_area" and setup.scene.data["irreversible"] and setup.u0.max() == 0


def test_calibration_block_hits_the_targets():
    """``model = "continuum"``: the material's continuum constants are the targets (closed form, to round-off)."""
    text = _with(
        _with(SMALL, "[material]\npotential", '[calibration]\nmodel = "continuum"\npotential'),
        "fp0 = 1.0\nfinf = 0.05\n",
        "shear_modulus = 2.5\nwave_speed = 0.5\nenergy_release_rate = 0.03\n",
    )
    m = _scene.build(_scene.parse(text, "cal.toml")).model.material
    np.testing.assert_allclose([m.shear_modulus, m.wave_speed, m.energy_release_rate], [2.5, 0.5, 0.03], rtol=1e-14)


PMMA = """
name = "pmma"
[calibration]
shear_modulus = 1.19e9      # Pa
energy_release_rate = 350.0 # J/m^2
horizon = 1e-3              # m: m = 3
{density}
[grid]
shape = [12, 12]
size = [0.004, 0.004]       # spacing 1/3 mm
boundary = "periodic"
[time]
duration = 1e-7
[outputs]
saves = 1
"""


@pytest.mark.parametrize("density", ["density = 1190.0", "wave_speed = 1000.0", "density = 1190.0\nwave_speed = 1000.0"])
def test_calibration_fits_the_discrete_model_the_scene_runs(density):
    """By default ``[calibration]`` fits the run's model (m = 3): G_h, G_c,h, c_s,h are the targets.

    The fit is the closed form (fp0 = G / S_G, finf = G_c / S_c), so only round-off of the
    stencil sums separates the model's constants from the targets (rtol 1e-12); the
    continuum constants of the same material are 5.7% and 9.4% away (the old behaviour).
    """
    model = _scene.parse(PMMA.format(density=density), "pmma.toml").model()
    assert model.grid.spacing == pytest.approx(1e-3 / 3, rel=1e-15)
    np.testing.assert_allclose(
        [model.shear_modulus, model.energy_release_rate, model.wave_speed, model.material.density],
        [1.19e9, 350.0, 1000.0, 1190.0],
        rtol=1e-12,
    )
    assert abs(float(model.material.shear_modulus) / 1.19e9 - 1) > 0.03


def test_calibration_needs_a_wave_speed_or_a_density():
    with pytest.raises(SceneError, match="calibration: needs wave_speed .* or density; got neither"):
        _scene.parse(PMMA.format(density=""), "pmma.toml")
    with pytest.raises(SceneError, match="calibration: .*density"):  # inconsistent: 1190 kg/m^3 and 1000 m/s give 1.19 GPa
        _scene.parse(PMMA.format(density="density = 1000.0\nwave_speed = 1000.0"), "pmma.toml").build()


def _fitted_scene(fit, shape: int, size: float) -> str:
    """A scene of ``fit``'s ``[material]`` table (as peridax calibrate writes it) on a periodic ``shape``-square grid."""
    grid = f'[grid]\nshape = [{shape}, {shape}]\nsize = [{size!r}, {size!r}]\nboundary = "periodic"\n'
    return 'name = "fitted"\n' + pdx.calibration.fit_to_toml(fit) + grid + "[time]\nduration = 1e-7\n[outputs]\nsaves = 1\n"


def test_material_fitted_on_one_grid_is_refused_on_another():
    """A discrete fit records its spacing; the same table on a grid of another spacing (m = 4, not 3) is refused."""
    targets = dict(shear_modulus=1.19e9, wave_speed=1000.0, energy_release_rate=350.0, horizon=1e-3)
    fit = pdx.calibrate(**targets, grid=pdx.Grid((8, 8), 1e-3 / 3))
    table = tomllib.loads(pdx.calibration.fit_to_toml(fit))["material"]
    assert table["fitted_model"] == "discrete" and table["fitted_spacing"] == 1e-3 / 3
    model = _scene.parse(_fitted_scene(fit, 12, 0.004), "fitted.toml").model()  # spacing 1/3 mm: the fitted grid
    np.testing.assert_allclose([model.shear_modulus, model.energy_release_rate], [1.19e9, 350.0], rtol=1e-12)
    with pytest.raises(
        SceneError, match=r"material.fitted_spacing: .*spacing 0.000333333 .*m = horizon / spacing = 3\).* 0.00025 \(m = 4\)"
    ):
        _scene.parse(_fitted_scene(fit, 16, 0.004), "fitted.toml")
    continuum = pdx.calibrate(**targets)  # continuum constants: no grid to compare, any spacing runs them
    assert tomllib.loads(pdx.calibration.fit_to_toml(continuum))["material"]["fitted_model"] == "continuum"
    assert _scene.parse(_fitted_scene(continuum, 16, 0.004), "fitted.toml").model().grid.spacing == 0.00025


def test_dumps_quotes_strings_and_keeps_floats_exact():
    data = {"name": 'a "b" \\ c', "x": 0.1 + 0.2, "t": {"k": [1, 2.5e-17], "flag": True}}
    assert tomllib.loads(dumps(data)) == data


def test_scene_file_not_found_lists_embedded():
    with pytest.raises(SceneError, match="neither an embedded scene .*mode3_edge_crack"):
        _scene.load("/nonexistent/scene.toml")


def test_public_names():
    assert pdx.scene.load is _scene.load and pdx.scene.build is _scene.build and pdx.scene.SceneError is SceneError


NOTCHED = SMALL.replace(
    'name = "small"',
    'name = "notched"\nnotch = [[[-0.1, 0.5], [0.4, 0.5]], [[0.6, 0.3], [0.8, 0.3], [0.8, 0.5]]]\nirreversible = true\nquadrature = "full_compatible"',
)


def test_new_keys_reach_the_model_and_the_run():
    """notch (two polylines), irreversible, quadrature and health limits end up in Model and simulate's arguments."""
    scene = _scene.Scene.from_toml(_with(NOTCHED, "[time]", "[health]\nmax_displacement = 2.0\n[time]"), "notched.toml")
    model, run = scene.model(), scene.simulate_kwargs()
    assert model.quadrature == "full_compatible" and run["irreversible"] is True and run["max_displacement"] == 2.0
    assert "max_energy_residual" not in run  # a limit not set is not passed
    one = pdx.Model(model.material, model.grid, "full_compatible", notch=[[-0.1, 0.5], [0.4, 0.5]])
    other = pdx.Model(model.material, model.grid, "full_compatible", notch=[[0.6, 0.3], [0.8, 0.3], [0.8, 0.5]])
    cut = ~np.asarray(model.bonds.intact)
    assert cut.sum() > 0 and np.array_equal(cut, ~np.asarray(one.bonds.intact) | ~np.asarray(other.bonds.intact))
    assert tomllib.loads(scene.text) == scene.data and _scene.Scene.from_toml(scene.text).data == scene.data


def test_from_dict_equals_from_toml_and_does_not_touch_its_input():
    data = tomllib.loads(NOTCHED)
    kept = tomllib.loads(NOTCHED)
    scene = _scene.Scene.from_dict(data, "dict")
    assert data == kept and scene.data == _scene.Scene.from_toml(NOTCHED).data
    np.testing.assert_array_equal(scene.initial()[0], _scene.Scene.from_toml(NOTCHED).initial()[0])
    with pytest.raises(TypeError, match="data must be a dict"):
        _scene.Scene.from_dict("name = 'x'")


def test_mask_shapes_and_file(tmp_path):
    """Voids from rectangles, disks and polygons; a .npy body read relative to the scene file; voids of a dirichlet grid held at 0."""
    shapes = _with(
        SMALL,
        "[time]",
        "[mask]\nrectangles = [[0.0, 0.0, 0.25, 0.25]]\ndisks = [[0.75, 0.75, 0.1]]\npolygons = [[[0.6, 0.1], [0.9, 0.1], [0.9, 0.35]]]\n[time]",
    )
    setup = _scene.Scene.from_toml(shapes, "mask.toml").build()
    x = np.asarray(setup.model.grid.coordinates())
    X, Y = x[..., 0], x[..., 1]
    triangle = (X > 0.6) & (X < 0.9) & (Y > 0.1) & (Y < 0.1 + 5 / 6 * (X - 0.6))  # no node on an edge
    expected = ~((X <= 0.25) & (Y <= 0.25)) & (np.hypot(X - 0.75, Y - 0.75) > 0.1) & ~triangle
    np.testing.assert_array_equal(setup.model.grid.mask, expected)
    g = np.asarray(setup.boundary_displacement(jnp.asarray(0.3), jnp.asarray(x)))
    assert np.all(g[~expected] == 0) and np.all(g[expected] != 0)  # voids clamped; the body sees the collar's field
    np.save(tmp_path / "body.npy", expected)
    (tmp_path / "s.toml").write_text(_with(SMALL, "[time]", '[mask]\nfile = "body.npy"\n[time]'))
    scene = _scene.load(str(tmp_path / "s.toml"))
    np.testing.assert_array_equal(scene.model().grid.mask, expected)
    assert _scene.parse(scene.text, "stored").data == scene.data  # the stored scene holds the absolute path
    np.save(tmp_path / "wrong.npy", expected[:-1])
    (tmp_path / "w.toml").write_text(_with(SMALL, "[time]", '[mask]\nfile = "wrong.npy"\n[time]'))
    with pytest.raises(
        SceneError,
        match=r"mask.file: must hold a boolean array of shape grid.shape = \(24, 24\); .*wrong.npy holds bool \(23, 24\)",
    ):
        _scene.load(str(tmp_path / "w.toml"))


HOSTILE = [
    "two\nlines",
    "tab\tand\rreturn",
    "nul\x00 bell\x07 esc\x1b del\x7f",
    'quote " and \\ back',
    "\u00e9t\u00e9 \u2603 \U0001f600",
    "\\u0041 not an escape",
    "'''",
    '"""',
    "\x85\u2028 separators",
]


@pytest.mark.parametrize("text", HOSTILE)
def test_dumps_writes_valid_toml_for_hostile_strings(text):
    data = {"name": text, "description": text, "t": {"k": [text, 1.5], "s": text}, "a": [{"p": text}]}
    assert tomllib.loads(dumps(data)) == data


@settings(max_examples=200, deadline=None)
@given(st.text(), st.text(min_size=1))
def test_dumps_round_trips_any_string(value, key):
    data = {"name": value, key: value, "t": {key: [value]}}
    assert tomllib.loads(dumps(data)) == data


# -- values the schema accepts that the run cannot represent: refused before any work ----------


@pytest.mark.parametrize("duration", ["1e9", "1e308"])
def test_step_count_past_int32_is_refused(duration):
    with pytest.raises(SceneError, match=r"time.duration: gives .* more than 2147483647 steps"):
        _scene.parse(SMALL, "small.toml", (f"time.duration={duration}",)).build()


@pytest.mark.parametrize("key", ["initial.cracks.0.jump", "loading.collar.amplitude", "initial.noise"])
def test_field_values_that_overflow_the_dtype_are_refused(key):
    """1e30 squared overflows float32 (refused there), not float64; 1e300 squared overflows both."""
    where = re.escape(key.replace(".0.", "[0]."))
    with jax.enable_x64(False), pytest.raises(SceneError, match=rf"{where}: must be at most 1.845e\+19"):
        _scene.parse(SMALL, "small.toml", (f"{key}=1e30",)).build()
    assert _scene.parse(SMALL, "small.toml", (f"{key}=1e30",)).build().u0.dtype == jnp.float64
    with pytest.raises(SceneError, match=where):
        _scene.parse(SMALL, "small.toml", (f"{key}=1e300",)).build()


def test_calibration_that_derives_no_density_is_refused():
    text = _with(
        _with(SMALL, "[material]\npotential", "[calibration]\npotential"),
        "fp0 = 1.0\nfinf = 0.05\n",
        "shear_modulus = 1.0\nwave_speed = 1e-300\nenergy_release_rate = 0.03\n",
    )
    with pytest.raises(SceneError, match=r"calibration.wave_speed: gives the density G / c_s\^2 = inf"):
        _scene.parse(text, "cal.toml").build()
    with jax.enable_x64(False), pytest.raises(SceneError, match="calibration.wave_speed: .* float32"):
        _scene.parse(text.replace("1e-300", "1e-20"), "cal.toml").build()  # 1e40 kg/m^2: past float32


def test_material_outside_the_dtype_is_refused():
    with jax.enable_x64(False), pytest.raises(SceneError, match=r"material.fp0: gives fp0 = 1e\+300, outside the float32 range"):
        _scene.parse(SMALL, "small.toml", ("material.fp0=1e300",)).build()


def _collar_run(setup, collar, steps: int = 4):
    """``steps`` steps of ``setup``'s scene with ``collar`` as its boundary displacement: the final u (m)."""
    kw = {**setup.simulate_kwargs(), "steps": steps, "save_every": steps, "boundary_displacement": collar}
    return pdx.simulate(setup.model, setup.u0, setup.v0, **kw).u[-1]


@pytest.mark.filterwarnings("ignore:peridax. a peridax entry point:RuntimeWarning")  # simulate under vmap/grad
@pytest.mark.slow
def test_collar_loads_are_traced_one_compile_grad_and_vmap(monkeypatch):
    """The collar's amplitude is a pytree leaf: loads share one compiled run; grad and vmap over it work.

    Trace count: the run's body (solve_model) is traced once for the scenes with loads 0.1 and
    0.13 m and the four finite-difference runs (a static amplitude traced each again). grad (one
    program, vmapped over the two loads, its aux the final u): d/dA of sum u_final^2 against a
    central difference of step 1e-6 m in float64 (truncation ~(1e-6 / 0.1)^2 = 1e-10 relative,
    round-off ~1e-16 / 1e-6 = 1e-10: rtol 1e-7); the vmapped final u equals the two runs.
    """
    from peridax.integrate import _simulate

    traced = []
    solve = _simulate.solve_model
    monkeypatch.setattr(_simulate, "solve_model", lambda *a: (traced.append(1), solve(*a))[1])
    small = ("grid.shape=[12,12]", "material.horizon=0.1")  # m = 1.2: a 12-bond stencil, a quick compile
    one, two = (_scene.parse(SMALL, "small.toml", (*small, f"loading.collar.amplitude={a}")).build() for a in (0.1, 0.13))
    runs = [np.asarray(_collar_run(s, s.boundary_displacement)) for s in (one, two)]
    assert len(traced) == 1, "a second load value compiled the run again"
    collar, da = one.boundary_displacement, 1e-6
    energy = lambda a: float(jnp.sum(_collar_run(one, collar.with_load(a)) ** 2))
    differences = [(energy(a + da) - energy(a - da)) / (2 * da) for a in (0.1, 0.13)]
    assert len(traced) == 1 and not np.array_equal(*runs)

    def squared(a):
        u = _collar_run(one, collar.with_load(a))
        return jnp.sum(u**2), u

    (_, finals), slopes = jax.vmap(jax.value_and_grad(squared, has_aux=True))(jnp.asarray([0.1, 0.13]))
    np.testing.assert_allclose(np.asarray(slopes), differences, rtol=1e-7)
    np.testing.assert_allclose(np.asarray(finals), np.stack(runs), rtol=0, atol=1e-14)
