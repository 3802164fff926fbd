"""Calibration: forward maps, closed form and fitted inverse, identifiability, discrete models, simulation."""

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax import scene as _scene
from peridax.calibration import _forward, _pulse
from peridax.calibration._calibrate import closed_form
from peridax.calibration._report import calibration_table, fit_to_toml
from peridax.model._stencil import QUADRATURES
from peridax.scene import material as scene_material

POTENTIALS = (pdx.Exponential, pdx.Arctan, pdx.Rational)
INFLUENCES = (pdx.Constant(), pdx.Linear(), pdx.Polynomial([1.0, 0.0, -0.5]), pdx.Bernstein([1.0, 0.4, 0.2]))


def _rel(a, b):
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


# -- round trip ----------------------------------------------------------------


@pytest.fixture(scope="module")
def targets():
    """50 target sets, log-uniform over 6 decades in each constant."""
    rng = np.random.default_rng(0)
    g = 10.0 ** rng.uniform(4, 10, 50)  # Pa
    c = 10.0 ** rng.uniform(1, 7, 50)  # m/s
    gc = 10.0 ** rng.uniform(-2, 4, 50)  # J/m^2
    return g, c, gc


@pytest.mark.parametrize("potential", POTENTIALS)
@pytest.mark.parametrize("influence", INFLUENCES, ids=lambda j: type(j).__name__)
def test_round_trip_closed_form_50_sets(targets, potential, influence):
    g, c, gc = targets

    def fit(g, c, gc):
        mat = closed_form(
            shear_modulus=g, energy_release_rate=gc, density=g / c**2, horizon=1e-3, potential=potential, influence=influence
        )
        return mat.shear_modulus, mat.wave_speed, mat.energy_release_rate

    got = jax.vmap(fit)(jnp.asarray(g), jnp.asarray(c), jnp.asarray(gc))
    for have, want in zip(got, (g, c, gc)):
        assert np.max(_rel(have, want)) < 1e-8


@pytest.mark.parametrize("potential", POTENTIALS)
def test_calibrate_reproduces_targets(targets, potential):
    g, c, gc = targets
    for i in range(0, 50, 5):  # calibrate returns the closed form here, checked on all 50 sets above
        fit = pdx.calibrate(shear_modulus=g[i], wave_speed=c[i], energy_release_rate=gc[i], horizon=1e-3, potential=potential)
        assert fit.converged and fit.message == "closed form (0 iterations)" and fit.iterations == 0
        mat = fit.material
        assert max(_rel(mat.shear_modulus, g[i]), _rel(mat.wave_speed, c[i]), _rel(mat.energy_release_rate, gc[i])) < 1e-8
        assert fit.identifiability.rank == 3 and fit.identifiability.parameters == ("fp0", "finf", "density")


@pytest.mark.parametrize("m", [2, 3, 4])
@pytest.mark.parametrize("influence", INFLUENCES[:3], ids=lambda j: type(j).__name__)
def test_discrete_calibration_hits_model_constants(m, influence):
    eps, g, c, gc = 1e-3, 2.5e9, 1400.0, 350.0
    grid = pdx.Grid((16, 16), eps / m)
    fit = pdx.calibrate(shear_modulus=g, wave_speed=c, energy_release_rate=gc, horizon=eps, influence=influence, grid=grid)
    model = pdx.Model(fit.material, grid)
    assert fit.converged
    assert _rel(model.shear_modulus, g) < 1e-8 and _rel(model.energy_release_rate, gc) < 1e-8
    assert _rel(jnp.sqrt(model.shear_modulus / fit.material.density), c) < 1e-8
    # the continuum constants of the same material are off by the quadrature error
    assert _rel(fit.material.shear_modulus, g) > 1e-3


FREE_SETS = {"closed form": ("fp0", "finf"), "free J": ("fp0", "finf", "influence")}
MATRIX_GRID = pdx.Grid((16, 16), 1e-3 / 3)  # one small periodic grid: every fit of a kind shares its compilation


MATRIX = [(q, p, "closed form") for q in QUADRATURES for p in POTENTIALS] + [(q, pdx.Exponential, "free J") for q in QUADRATURES]


@pytest.mark.parametrize("quadrature,potential,free", MATRIX, ids=lambda x: getattr(x, "__name__", x))
def test_discrete_calibration_matrix(quadrature, potential, free):
    """``Model(fit.material, grid, quadrature)`` hits G, c_s and G_c for every quadrature, potential and free set.

    The free-J fits are given the dispersion of a known discrete model (5 points along x), so a
    solution exists; the model built from the fit must then reproduce its G_h, c_h and G_c,h.
    G_h, G_c,h and w_h(k) see the potential only through fp0 and finf, so the free-J fits (one
    L-BFGS compilation each, ~25 s) run with one family; the closed form covers all three.
    """
    true = pdx.Material(potential(3e9, 40.0), pdx.Bernstein([1.0, 0.6, 0.3]), horizon=1e-3, density=2500.0)
    reference = pdx.Model(true, MATRIX_GRID, quadrature)
    data = dict(
        shear_modulus=float(reference.shear_modulus),
        wave_speed=float(reference.wave_speed),
        energy_release_rate=float(reference.energy_release_rate),
    )
    extra = {}
    if free == "free J":
        k = np.linspace(0.5, 6.0, 5) / 1e-3
        extra = dict(dispersion=(k, np.asarray(_forward.dispersion(reference, k))), influence=pdx.Bernstein([1.0, 1.0, 1.0]))
    fit = pdx.calibrate(
        **data, **extra, horizon=1e-3, potential=potential, free=FREE_SETS[free], grid=MATRIX_GRID, quadrature=quadrature
    )
    assert fit.converged, fit.message
    model = pdx.Model(fit.material, MATRIX_GRID, quadrature=quadrature)
    for name, value in data.items():
        assert _rel(getattr(model, name), value) < 1e-8, name


def test_compatible_factor_follows_a_swapped_material():
    """A material swapped into a compatible model by ``tree_at`` keeps ``G_h = G`` (the factor lives in the weights)."""
    import equinox as eqx

    model = pdx.Model(pdx.Material(pdx.Exponential(1.0, 1.0), pdx.Linear(), horizon=1e-3), MATRIX_GRID, "full_compatible")
    other = pdx.Material(pdx.Exponential(7.0, 2.0), pdx.Bernstein([1.0, 0.2, 0.9]), horizon=1e-3, density=3.0)
    swapped = eqx.tree_at(lambda m: m.material, model, other)
    assert _rel(swapped.shear_modulus, other.shear_modulus) < 1e-13
    assert _rel(swapped.energy_release_rate, pdx.Model(other, MATRIX_GRID, "full_compatible").energy_release_rate) < 1e-13
    # d G_h / d fp0 through the swap is the continuum G / fp0 (the factor is differentiable)
    grad = jax.grad(lambda f: eqx.tree_at(lambda m: m.material.potential.fp0, swapped, f).shear_modulus)(7.0)
    assert _rel(grad, other.shear_modulus / 7.0) < 1e-12


def test_model_wave_speed_is_the_long_wave_limit():
    """``Model.wave_speed = sqrt(G_h / rho)`` equals ``w_h(k) / k`` as ``k -> 0`` (defect O((k eps)^2) = 1e-10 here)."""
    for quadrature in ("partial_area", "full_compatible"):
        model = pdx.Model(pdx.Material(pdx.Arctan(2e9, 5.0), pdx.Linear(), horizon=1e-3, density=1200.0), MATRIX_GRID, quadrature)
        k = 1e-5 / 1e-3
        assert _rel(_forward.dispersion(model, k) / k, model.wave_speed) < 1e-9
        assert _rel(model.wave_speed, jnp.sqrt(model.shear_modulus / 1200.0)) < 1e-15


# -- forward maps -------------------------------------------------------------


def test_strength_scaling_and_small_strain_limit():
    base = pdx.Material(pdx.Exponential(2.0, 0.05), pdx.Linear(), horizon=0.1, density=3.0)
    tau0 = _forward.shear_strength(base)
    scaled = pdx.Material(pdx.Exponential(8.0, 0.2), pdx.Linear(), horizon=0.4, density=3.0)  # fp0 finf / eps x 4
    assert _rel(_forward.shear_strength(scaled), 2.0 * tau0) < 1e-10
    assert _rel(_forward.shear_stress(base, 1e-7) / 1e-7, base.shear_modulus) < 1e-9
    model = pdx.Model(base, pdx.Grid((16, 16), 0.1 / 3))
    assert _rel(_forward.shear_stress(model, 1e-7) / 1e-7, model.shear_modulus) < 1e-9
    # the discrete strength approaches the continuum one as m grows
    # one stencil reach for all m, so that the models share one compiled strength
    models = [pdx.Model(base, pdx.Grid((48, 48), 0.1 / m), stencil_radius=9) for m in (2, 4, 8)]
    errors = [float(_rel(_forward.shear_strength(model), tau0)) for model in models]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.02
    c = pdx.calibration.constants(base)
    assert _rel(c.critical_strain, base.potential.rbar / np.sqrt(0.1)) < 1e-14


@pytest.fixture(scope="module")
def parameter_map():
    """Log-parameters -> (G, G_c, w(k) at 3 wavenumbers, strength), continuum and discrete."""
    grid = pdx.Grid((16, 16), 0.1 / 3)
    k = jnp.array([3.0, 20.0, 60.0])
    model0 = pdx.Model(pdx.Material(pdx.Exponential(1.0, 1.0), pdx.Bernstein([1.0, 0.5, 0.3]), horizon=0.1), grid)

    def material(p):
        e = jnp.exp(p)
        return pdx.Material(pdx.Exponential(e[0], e[1]), pdx.Bernstein(jnp.stack([1.0, e[2], e[3]])), horizon=e[4], density=e[5])

    def continuum(p):
        mat = material(p)
        return jnp.concatenate(
            [jnp.stack([mat.shear_modulus, mat.energy_release_rate, _forward.shear_strength(mat)]), mat.dispersion(k)]
        )

    def discrete(p):
        model = eqx_tree_at_material(
            model0, material(jnp.concatenate([p, jnp.log(jnp.array([0.1]))])[jnp.array([0, 1, 2, 3, 5, 4])])
        )
        return jnp.concatenate(
            [
                jnp.stack([model.shear_modulus, model.energy_release_rate, _forward.shear_strength(model)]),
                _forward.dispersion(model, k),
            ]
        )

    return continuum, discrete


def eqx_tree_at_material(model, mat):
    import equinox as eqx

    return eqx.tree_at(lambda m: m.material, model, mat)


@pytest.mark.parametrize("kind", ["continuum", "discrete"])
def test_gradients_match_finite_differences(parameter_map, kind):
    """d(G, G_c, strength, w(k)) / d log(fp0, finf, J weights, horizon, density) against central differences."""
    fn = parameter_map[0 if kind == "continuum" else 1]
    p = jnp.log(jnp.array([2.0, 0.05, 0.5, 0.3, 0.1, 3.0]))
    if kind == "discrete":
        p = p[jnp.array([0, 1, 2, 3, 5])]  # the stencil fixes the horizon
    step = 1e-5
    shifts = jnp.concatenate([jnp.eye(p.shape[0]), -jnp.eye(p.shape[0])]) * step
    values = jax.jit(jax.vmap(fn))(p + shifts)
    fd = (values[: p.shape[0]] - values[p.shape[0] :]).T / (2 * step)
    jac = jax.jit(jax.jacfwd(fn))(p)
    scale = jnp.abs(jax.jit(fn)(p))[:, None]
    assert float(jnp.max(jnp.abs(jac - fd) / scale)) < 1e-7


# -- crack energy -------------------------------------------------------------


def _torus_crack(model, a, b, height=1e3):
    """A band ``(a i + b j) mod P < P / 2`` of height ``height`` on the torus: two straight cracks with normal ``(a, b)``.

    ``P = gcd(a nx, b ny)`` is the period of ``a i + b j`` on the torus; each crack line has length
    ``nx ny |(a, b)| h / P``. Every bond of the stencil crosses at most one of them (its ``|a o_x + b o_y| < P / 2``).
    """
    nx, ny = model.grid.shape
    period = math.gcd(a * nx, b * ny)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    u = height * (((a * i + b * j) % period) < period / 2)
    return jnp.asarray(u, float), 2 * nx * ny * math.hypot(a, b) * model.grid.spacing / period


def _gc_direction(model, normal):
    return model.material.potential.finf * jnp.sum(model.weights * jnp.abs(model.offsets @ normal) * model.grid.spacing)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_crack_energy_per_length(m):
    """Energy per length of a fully opened crack at 0, 45 and atan(15/26) = 29.98 degrees.

    Equals ``finf sum_o w_o |o . n| h`` to round-off, so ``model.energy_release_rate`` (the crack along x)
    up to the direction dependence of the stencil (at m = 3, linear J: 2.7% at 45 degrees, 4.6% at 30).
    """
    mat = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=1e-2)
    theta = np.linspace(0.0, np.pi / 2, 91)
    for a, b, shape in [(0, 1, (16, 16)), (1, -1, (16, 16)), (15, -26, (52, 30))]:
        model = pdx.Model(mat, pdx.Grid(shape, 1e-2 / m))
        anisotropy = max(_rel(_gc_direction(model, np.array([np.cos(t), np.sin(t)])), model.energy_release_rate) for t in theta)
        u, length = _torus_crack(model, a, b)
        per_length = model.energy(u) / length
        assert _rel(per_length, _gc_direction(model, np.array([a, b]) / math.hypot(a, b))) < 1e-12
        assert _rel(per_length, model.energy_release_rate) <= anisotropy + 1e-12
        if a == 0:
            assert _rel(per_length, model.energy_release_rate) < 1e-12
        # the paper's 2 pi finf M_2 is off by far more than any quadrature error
        assert _rel(per_length, 2 * np.pi * 0.05 * mat.influence.moment(2)) > 0.3


def test_discrete_crack_energy_converges_to_4_finf_m2():
    mat = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=0.05)
    target = 4 * 0.05 * mat.influence.moment(2)
    errors = [float(_rel(pdx.Model(mat, pdx.Grid((64, 64), 0.05 / m)).energy_release_rate, target)) for m in (2, 4, 8, 16)]
    assert all(e1 < e0 for e0, e1 in zip(errors, errors[1:])) and errors[-1] < 0.01
    order = np.polyfit(np.log([2, 4, 8, 16]), np.log(errors), 1)[0]
    assert order < -0.9  # about first order in 1/m for partial areas


# -- wave speed through simulation --------------------------------------------


@pytest.fixture(scope="module")
def strip():
    h, m = 1e-3, 3
    grid = pdx.Grid((400, 4), h)
    setup = dict(source=100 * h, sensor=250 * h, width=4 * m * h)
    return grid, m * h, setup


def _run_setup(model, setup, dt=None):
    dt = 0.5 * float(model.stable_time_step()) if dt is None else dt
    return dict(setup, dt=dt, steps=300)


def _predicted_speed(model, width, dt):
    """Speed of a Gaussian pulse of ``width`` predicted by the dispersion formula alone.

    ``d / t_a`` with ``t_a = d <1 / c_g>``: the group slowness of the fully discrete (velocity
    Verlet) relation ``sin(w dt / 2) = (dt / 2) w_h(k)`` along x, averaged over the pulse's
    energy spectrum ``exp(-(k width)^2)``.
    """
    k = jnp.linspace(1e-3, 6.0 / width, 4001)  # the spectrum is exp(-36) at the end

    def omega(kk):
        return 2.0 / dt * jnp.arcsin(0.5 * dt * model.angular_frequency(jnp.stack([kk, 0.0 * kk])))

    weight = jnp.exp(-((k * width) ** 2))
    return float(jnp.sum(weight) / jnp.sum(weight / jax.vmap(jax.grad(omega))(k)))


@pytest.mark.slow
def test_pulse_arrival_wave_speed(strip):
    grid, eps, setup = strip
    target = dict(shear_modulus=1e9, wave_speed=1000.0, energy_release_rate=100.0, horizon=eps)
    errors = {}
    for name, g in (("continuum", None), ("discrete", grid)):
        fit = pdx.calibrate(**target, grid=g)
        model = pdx.Model(fit.material, grid)
        run = _run_setup(model, setup)
        errors[name] = float(_pulse.measured_wave_speed(model, **run) / 1000.0 - 1.0)
        predicted = _predicted_speed(model, setup["width"], run["dt"])
        defect = predicted / float(model.wave_speed) - 1.0  # the pulse's own dispersion: about -9e-4 here
        # The centroid of s(t)^2 is the spectrum-averaged group delay up to terms of second order in the
        # dispersion (the 1/c_g Jacobian of the spectral weight, the small left-running part that
        # v0 = -c_h du0/dx leaves): a tenth of the defect bounds them.
        assert abs(errors[name] - (predicted / 1000.0 - 1.0)) < 0.1 * abs(defect), name
    assert abs(errors["discrete"]) < 2e-3  # c_h = c exactly; what is left is the dispersion defect
    assert errors["continuum"] < -0.02  # linear J, m = 3: G_h is 6% low, so c is 3% slow


@pytest.mark.slow
def test_calibrate_fp0_through_simulation(strip):
    grid, eps, setup = strip
    fit = pdx.calibrate(shear_modulus=1e9, wave_speed=1000.0, energy_release_rate=100.0, horizon=eps)  # continuum: 3% slow
    model = pdx.Model(fit.material, grid)
    run = _run_setup(model, setup, dt=0.4 * float(model.stable_time_step()))
    fitted, errors = _pulse.calibrate_by_arrival(model, wave_speed=1000.0, iterations=3, **run)
    assert abs(errors[0]) > 0.02 and abs(errors[-1]) < 1e-6
    discrete = pdx.calibrate(shear_modulus=1e9, wave_speed=1000.0, energy_release_rate=100.0, horizon=eps, grid=grid)
    # fitted through the pulse = discrete closed form up to the pulse's own dispersion (a few 1e-3 in fp0)
    assert _rel(fitted.material.potential.fp0, discrete.material.potential.fp0) < 0.005


# -- identifiability ------------------------------------------------------------


@pytest.fixture(scope="module")
def shaped():
    """A known material with a curved J and its dispersion curve at k eps from 0.5 to 8."""
    true = pdx.Material(pdx.Arctan(3e10, 50.0), pdx.Bernstein([1.0, 0.6, 0.3]), horizon=2e-3, density=2500.0)
    k = np.linspace(0.5, 8.0, 8) / 2e-3
    data = dict(
        shear_modulus=float(true.shear_modulus),
        wave_speed=float(true.wave_speed),
        energy_release_rate=float(true.energy_release_rate),
    )
    return true, k, np.asarray(true.dispersion(k)), data


def _fit_shape(data, *, influence=None, free=("fp0", "finf", "influence"), **given):
    """``calibrate`` to the ``shaped`` targets in the arctan family, J a quadratic Bernstein polynomial with free weights unless given."""
    influence = pdx.Bernstein([1.0, 1.0, 1.0]) if influence is None else influence
    return pdx.calibrate(**data, horizon=2e-3, potential="arctan", influence=influence, free=free, **given)


def test_classic_targets_do_not_fix_the_shape_of_j(shaped):
    _, _, _, data = shaped
    fit = _fit_shape(data)
    ident = fit.identifiability
    assert not fit.converged and ident.rank == 3 and len(ident.parameters) == 5
    assert ident.identified == ("density",) and ident.condition_number == math.inf
    assert "fix fp0 M_2, finf M_2 and the density only" in ident.statement
    assert ident.suggestions["a dispersion curve (k eps from 0.5 to 8)"] == 5
    assert "not identifiable" in fit.message


def test_dispersion_recovers_the_shape_of_j(shaped):
    true, k, w, data = shaped
    fit = _fit_shape(data, dispersion=(k, w))
    assert fit.converged and fit.identifiability.rank == 5
    assert np.max(np.abs(np.asarray(fit.material.influence.weights) - np.array([1.0, 0.6, 0.3]))) < 1e-4
    assert _rel(fit.material.potential.fp0, true.potential.fp0) < 1e-4


def test_phase_speeds_are_dispersion_data(shaped):
    true, k, w, data = shaped
    wavelength, speed = 2 * np.pi / k, w / k
    fit = _fit_shape(data, phase_speed=(wavelength, speed))
    assert fit.converged and np.max(np.abs(np.asarray(fit.material.influence.weights) - np.array([1.0, 0.6, 0.3]))) < 1e-4


def test_fixed_parameters_come_from_a_potential_instance():
    pot = pdx.Rational(fp0=3e9, finf=1.0)
    fit = pdx.calibrate(
        energy_release_rate=40.0, density=1000.0, horizon=1e-3, potential=pot, influence="constant", free=("finf",)
    )
    assert fit.converged and fit.identifiability.parameters == ("finf",)
    assert float(fit.material.potential.fp0) == 3e9 and _rel(fit.material.energy_release_rate, 40.0) < 1e-12
    assert isinstance(fit.material.potential, pdx.Rational) and isinstance(fit.material.influence, pdx.Constant)


def test_strength_fixes_the_horizon():
    true = pdx.Material(pdx.Exponential(4e9, 30.0), pdx.Linear(), horizon=5e-4, density=1200.0)
    data = dict(
        shear_modulus=float(true.shear_modulus),
        wave_speed=float(true.wave_speed),
        energy_release_rate=float(true.energy_release_rate),
    )
    fit = pdx.calibrate(
        **data, shear_strength=float(_forward.shear_strength(true)), horizon=1e-3, free=("fp0", "finf", "horizon")
    )
    assert fit.converged and fit.identifiability.rank == 4
    assert _rel(fit.material.horizon, 5e-4) < 1e-8
    without = pdx.calibrate(**data, horizon=1e-3, free=("fp0", "finf", "horizon"))
    assert not without.converged and without.identifiability.suggestions["a shear strength"] == 4


# -- materials table, reports ---------------------------------------------------


@pytest.mark.parametrize("name", sorted(pdx.materials.TABLE))
def test_real_materials_calibrate(name):
    data = pdx.materials.get(name)
    assert "typical" in data.source and data.mode.startswith("I ")
    eps = 1e-3
    for grid in (None, pdx.Grid((16, 16), eps / 3)):
        fit = data.calibrate(eps, grid=grid)
        obj = fit.material if grid is None else pdx.Model(fit.material, grid)
        assert fit.converged
        assert (
            _rel(obj.shear_modulus, data.shear_modulus) < 1e-10
            and _rel(obj.energy_release_rate, data.energy_release_rate) < 1e-10
        )
        assert _rel(fit.material.density, data.density) < 1e-10
    assert 500 < data.wave_speed < 4000 and 1 < data.energy_release_rate < 1e5


def test_toml_block_round_trips_and_table_prints(shaped):
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    _, k, w, data = shaped
    for influence, free in ((pdx.Linear(), ("fp0", "finf")), (pdx.Bernstein([1.0, 1.0, 1.0]), ("fp0", "finf", "influence"))):
        fit = _fit_shape(data, influence=influence, free=free, dispersion=(k, w) if free[-1] == "influence" else None)
        text = fit_to_toml(fit)
        assert text.endswith("\n") and not text.endswith("\n\n")  # one final newline
        table = tomllib.loads(text)["material"]
        assert set(table) == {"potential", "influence", "fp0", "finf", "horizon", "density", "quadrature", "fitted_model"}
        mat = scene_material({"material": table})
        assert (
            _rel(mat.shear_modulus, data["shear_modulus"]) < 1e-12
            and _rel(mat.energy_release_rate, data["energy_release_rate"]) < 1e-12
        )
        text = calibration_table(fit)
        assert "shear_modulus" in text and "identifiability" in text and "wave speed, continuum" in text
        assert f"rank {len(fit.identifiability.parameters)} of {len(fit.identifiability.parameters)}" in text


def test_table_shows_both_wave_speeds_and_the_scene_runs_the_fitted_quadrature():
    """A grid fit prints the continuum sqrt(G / rho) and the discrete sqrt(G_h / rho); its TOML builds that model."""
    tomllib = pytest.importorskip("tomllib")
    grid = pdx.Grid((8, 8), 1e-3 / 3)
    fit = pdx.calibrate(
        shear_modulus=1e9, wave_speed=1200.0, energy_release_rate=100.0, horizon=1e-3, grid=grid, quadrature="full"
    )
    speeds = {
        line.split()[2]: float(line.split()[3]) for line in calibration_table(fit).splitlines() if line.startswith("wave speed,")
    }
    assert set(speeds) == {"continuum", "discrete"}
    assert _rel(speeds["discrete"], 1200.0) < 1e-7  # printed to 8 digits
    assert _rel(speeds["continuum"], float(fit.material.wave_speed)) < 1e-7 and _rel(speeds["continuum"], 1200.0) > 1e-3
    text = (
        fit_to_toml(fit)
        + '[grid]\nshape = [8, 8]\nsize = [0.00266666666666666667, 0.00266666666666666667]\nboundary = "periodic"\n'
    )
    text = 'name = "fitted"\n' + text + "[time]\nduration = 1e-6\n[outputs]\nsaves = 1\n"
    assert tomllib.loads(text)["material"]["quadrature"] == "full"
    model = _scene.build(_scene.parse(text, "fitted")).model
    assert model.quadrature == "full" and _rel(model.shear_modulus, 1e9) < 1e-8


# the fits of docs/calibration.md, run with x64 off (tests/conftest.py turns it on in this process)
_FLOAT32_FITS = textwrap.dedent(
    """
    import json
    import jax, numpy as np
    import peridax as pdx

    assert not jax.config.jax_enable_x64
    with jax.enable_x64(True):  # a known material's data, exactly
        true = pdx.Material(pdx.Exponential(3e10, 50.0), pdx.Bernstein([1.0, 0.6, 0.3]), horizon=2e-3, density=2500.0)
        k = np.linspace(0.5, 8.0, 8) / 2e-3
        w = np.asarray(true.dispersion(k))
        G, c, Gc = (float(x) for x in (true.shear_modulus, true.wave_speed, true.energy_release_rate))
    grid = pdx.Grid((16, 16), spacing=1e-3 / 3, boundary="periodic")  # G_h depends on m only: the page's 256^2 fits alike
    fits = {
        "continuum": pdx.calibrate(shear_modulus=1.11e9, wave_speed=966.0, energy_release_rate=292.0,
                                   horizon=1e-3, potential=pdx.Exponential, influence=pdx.Linear()),
        "discrete": pdx.calibrate(shear_modulus=1.11e9, wave_speed=966.0, energy_release_rate=292.0,
                                  horizon=1e-3, grid=grid, quadrature="partial_area"),
        "free J": pdx.calibrate(shear_modulus=G, wave_speed=c, energy_release_rate=Gc, dispersion=(k, w),
                                horizon=2e-3, influence=pdx.Bernstein([1.0, 1.0, 1.0]), free=("fp0", "finf", "influence")),
        "glass": pdx.materials.get("soda_lime_glass").calibrate(horizon=1e-3, grid=grid),
    }
    assert not jax.config.jax_enable_x64
    report = {n: [f.converged, f.iterations, f.message, str(f.material.potential.fp0.dtype)] for n, f in fits.items()}
    report["weights error"] = float(np.max(np.abs(np.asarray(fits["free J"].material.influence.weights) - [1.0, 0.6, 0.3])))
    print(json.dumps(report))
    """
)


@pytest.mark.slow
def test_docs_fits_converge_with_x64_off(tmp_path):
    env = {"PYTHONPATH": str(Path(__file__).resolve().parents[1]), "JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", _FLOAT32_FITS], env=env, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.splitlines()[-1])
    for name in ("continuum", "discrete", "glass"):
        assert report[name] == [True, 0, "closed form (0 iterations)", "float64"], report[name]
    converged, iterations, message, dtype = report["free J"]
    assert converged and 0 < iterations < 2000 and dtype == "float64", report["free J"]
    assert message.startswith(f"L-BFGS (optax) from the closed form: {iterations} iterations, gradient norm")
    assert report["weights error"] < 1e-4


# -- bad input ------------------------------------------------------------------


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_or_non_finite_targets(bad):
    with pytest.raises(ValueError, match="energy_release_rate must be finite and > 0"):
        pdx.calibrate(shear_modulus=1e9, wave_speed=1e3, energy_release_rate=bad, horizon=1e-3)
    with pytest.raises(ValueError, match=r"dispersion\[1\] must be finite and > 0"):
        pdx.calibrate(shear_modulus=1e9, wave_speed=1e3, dispersion=([1.0, 2.0], [1.0, bad]), horizon=1e-3)


def test_inconsistent_density_modulus_and_speed():
    with pytest.raises(ValueError, match="inconsistent.*consistency_rtol"):
        pdx.calibrate(shear_modulus=1e9, wave_speed=1e3, energy_release_rate=1.0, density=1100.0, horizon=1e-3)
    fit = pdx.calibrate(shear_modulus=1e9, wave_speed=1e3, energy_release_rate=1.0, density=1000.0 * (1 + 1e-9), horizon=1e-3)
    assert fit.converged


def test_too_few_targets_answered_with_the_report():
    fit = pdx.calibrate(wave_speed=1e3, energy_release_rate=1.0, horizon=1e-3)  # G unknown: fp0 and density only as G / density
    assert not fit.converged and fit.identifiability.rank == 2 and len(fit.identifiability.parameters) == 3
    assert "finf" in fit.identifiability.identified and "Left free" in fit.message


def test_contradictory_dispersion_is_not_a_success(shaped):
    true, k, w, data = shaped
    wiggly = w * (1 + 0.02 * np.sin(np.arange(k.size)))  # no J of degree 1 fits this curve
    fit = _fit_shape(data, dispersion=(k, wiggly), influence=pdx.Bernstein([1.0, 1.0]))
    assert not fit.converged and "no material of this family" in fit.message
    assert fit.max_residual > 1e-3 and np.max(np.abs(fit.residuals["dispersion"])) == pytest.approx(fit.max_residual)


def test_iteration_cap_reports_not_converged(shaped):
    _, k, w, data = shaped
    fit = _fit_shape(data, dispersion=(k, w), max_iter=2)
    assert not fit.converged and "max_iter=2" in fit.message and fit.iterations == 2


def test_bad_names_and_combinations():
    base = dict(shear_modulus=1e9, wave_speed=1e3, energy_release_rate=1.0, horizon=1e-3)
    with pytest.raises(ValueError, match="potential must be one of"):
        pdx.calibrate(**base, potential="gaussian")
    with pytest.raises(ValueError, match="free must be one of"):
        pdx.calibrate(**base, free=("fp0", "stiffness"))
    with pytest.raises(ValueError, match="Bernstein"):
        pdx.calibrate(**base, free=("fp0", "finf", "influence"))
    with pytest.raises(ValueError, match="horizon' cannot be free"):
        pdx.calibrate(**base, free=("fp0", "finf", "horizon"), grid=pdx.Grid((16, 16), 1e-3 / 3))
    with pytest.raises(ValueError, match="'finf' is not free, so potential must be an instance"):
        pdx.calibrate(**base, free=("fp0",))
    with pytest.raises(ValueError, match="influence must be one of"):
        pdx.calibrate(**base, influence="gaussian")
    with pytest.raises(ValueError, match="density: give a density"):
        pdx.calibrate(shear_modulus=1e9, energy_release_rate=1.0, horizon=1e-3)
    with pytest.raises(ValueError, match="name must be one of"):
        pdx.materials.get("unobtainium")
