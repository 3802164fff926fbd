"""Irreversible bonds and the fracture scenes: mode III edge crack, nucleation without a notch."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax import experiments as scenes
from peridax.model import _irreversible as irr

N = 24


@pytest.fixture(scope="module")
def small():
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / N)
    return pdx.Model(mat, pdx.Grid((N, N), 1.0 / N, boundary="dirichlet"), notch=[[-0.1, 0.5], [0.4, 0.5]])


def _field(model, key, scale=0.8):
    return scale * float(model.material.potential.rbar) * math.sqrt(3.0 / N) * jax.random.normal(key, model.grid.shape)


@jax.jit
def _identities(model, u, collar):
    zero = jnp.zeros((len(model.offsets),) + model.grid.shape)
    kappa = irr.update_history(model, 1.3 * u, collar, zero)  # a history from a larger field: unloading now
    new = irr.update_history(model, 1.6 * u, collar, kappa)  # then loading past it
    return dict(
        kappa=kappa,
        force=irr.force(model, u, collar, kappa),
        grad=-jax.grad(irr.energy, argnums=1)(model, u, collar, kappa) / model.grid.cell_area,
        energy_no_history=irr.energy(model, u, collar, zero),
        energy_reversible=model.energy(u, collar),
        force_no_history=irr.force(model, u, collar, zero),
        force_reversible=-jax.grad(model.energy)(u, collar) / model.grid.cell_area,
        before=irr.energy(model, 1.6 * u, collar, kappa) + irr.dissipated(model, kappa),
        after=irr.energy(model, 1.6 * u, collar, new) + irr.dissipated(model, new),
        dissipated=(irr.dissipated(model, kappa), irr.dissipated(model, new)),
    )


@pytest.mark.slow
def test_irreversible_force_is_gradient_and_update_moves_energy_to_dissipation(small):
    u = _field(small, jax.random.PRNGKey(0))
    r = _identities(small, u, 0.01 * jnp.ones(small.padded_shape))
    assert int(jnp.sum(r["kappa"] > 0)) > 0
    scale = float(jnp.abs(r["force"]).max())
    np.testing.assert_allclose(np.asarray(r["force"]), np.asarray(r["grad"]), rtol=0, atol=1e-12 * scale)
    # without history the kernels are the reversible model's
    assert float(r["energy_no_history"]) == pytest.approx(float(r["energy_reversible"]), rel=1e-13)
    np.testing.assert_allclose(np.asarray(r["force_no_history"]), np.asarray(r["force_reversible"]), rtol=0, atol=1e-12 * scale)
    # raising the history at fixed u only moves energy from stored to dissipated
    assert float(r["dissipated"][1]) > float(r["dissipated"][0]) > 0
    assert float(r["after"]) == pytest.approx(float(r["before"]), rel=1e-13)
    # softened bonds stay broken for the diagnostics
    assert int(pdx.fracture.critical_count(small, u, history=r["kappa"]).sum()) > int(pdx.fracture.critical_count(small, u).sum())


# -- mode III edge crack --------------------------------------------------------------


def _scene(irreversible, courant):
    return scenes.mode_iii_edge_crack(resolution=N, load=1.4, courant=courant, irreversible=irreversible)


@pytest.fixture(scope="module", params=[False, True], ids=["reversible", "irreversible"])
def mode_iii(request):
    """The scene at dt and, with the same number of steps (same compiled run), at dt / 2 over half the time."""
    model, u0, v0, run = _scene(request.param, 0.4)
    sol = pdx.simulate(model, u0, v0, **run)
    half = pdx.simulate(model, u0, v0, **{**run, "dt": 0.5 * run["dt"]})
    return model, run, sol, half


@pytest.mark.slow
def test_mode_iii_crack_runs_straight_below_wave_speed(mode_iii):
    model, run, sol, _ = mode_iii
    track = scenes.track_crack(model, sol, origin=(0.0, 0.5), collar=run["boundary_displacement"])
    h = model.grid.spacing
    tip_x = track["tip"][:, 0]
    assert tip_x[0] < 0.5 and tip_x[-1] > 1.5  # the notch ends at 0.5; the crack runs most of the 2 m plate
    assert np.all(np.abs(track["tip"][:, 1] - 0.5) < 2 * h)
    assert scenes.path_deviation(model, track["damage"], line_y=0.5, x_from=0.5) < 2 * h
    assert 0.2 < track["speed"].max() / float(model.material.wave_speed) < 1.0


def test_mode_iii_energy_balance_closes_at_second_order(mode_iii):
    """The residual is the integrator's: halving dt divides it by about 4 (reversible and irreversible)."""
    model, run, sol, half = mode_iii

    def balance(s):  # E(t) - E(0) + int b_t u - W_collar (J/m): the residual times its scale
        return np.abs(np.asarray(s.energy_residual * s.energy_scale))

    coarse, fine = balance(sol)[: len(sol.t) // 2 + 1].max(), balance(half).max()
    # relative to the largest energy of the run (the residual's scale before it became the energy put in)
    largest = max(float(np.max(np.abs(np.asarray(e)))) for e in (sol.kinetic, sol.potential, sol.collar_work))
    assert coarse / largest < 5e-3
    assert coarse / fine > 3.0, (coarse, fine)
    if run["irreversible"]:
        assert float(sol.dissipated[-1]) > 0.5 * float(model.energy_release_rate)  # a crack of length >~ 1 m dissipated
        assert pdx.fracture.bond_history(sol).shape == (len(model.offsets),) + model.grid.shape
    else:
        assert sol.dissipated is None and sol.history is None
        with pytest.raises(ValueError, match="no bond history"):
            pdx.fracture.bond_history(sol)


# -- nucleation without a notch -----------------------------------------------------


@pytest.mark.slow
def test_nucleation_site_predicted_before_onset():
    """The first critically stretched bonds appear within a horizon of the maximum of A_nu taken just before."""
    model, u0, v0, run = scenes.nucleation_plate(resolution=N)
    sol = pdx.simulate(model, u0, v0, **run)
    report = scenes.nucleation_report(model, sol, collar=run["boundary_displacement"])
    eps = float(model.material.horizon)
    assert 0 < report["onset_save"] < len(sol.t) - 1
    assert report["a_max_before"] < 0  # no bond was critical yet
    assert report["distance"] < eps
    assert math.isfinite(report["angle_deg"])  # never NaN: fewer than 3 damaged nodes is a ValueError
    with pytest.raises(ValueError, match="later"):
        scenes.nucleation_report(model, sol, collar=run["boundary_displacement"], later=-1)


def test_scene_bad_input(small):
    with pytest.raises(ValueError, match="history must have shape"):
        pdx.damage(small, jnp.zeros(small.grid.shape), history=jnp.zeros(small.grid.shape))
    with pytest.raises(ValueError, match="resolution must be even"):
        scenes.mode_iii_edge_crack(resolution=25)
    with pytest.raises(ValueError, match="notch_length"):
        scenes.mode_iii_edge_crack(notch_length=3.0)
    with pytest.raises(ValueError, match="load"):
        scenes.mode_iii_edge_crack(load=0.0)
    with pytest.raises(ValueError, match="inclusion_radius"):
        scenes.nucleation_plate(inclusion_radius=0.4)


@pytest.mark.parametrize("boundary", ["periodic", "dirichlet", "free"])
def test_one_notch_cuts_model_bonds_and_local_links_alike(boundary):
    """Model(notch=) and LocalModel(crack=) cut by one rule: the model's unit-offset bonds are the local links.

    The polyline passes through nodes' coordinate lines and ends on one (x = 0.5 h, 3.5 h),
    where a rule with another tolerance would decide differently; a bond and its reverse are
    cut together (checked on the periodic grid, where every reverse exists).
    """
    n = 16
    h = 1.0 / n
    grid = pdx.Grid((n, n), h, boundary)
    notch = [(0.5 * h, 7.5 * h), (3.5 * h, 7.0 * h), (11.0 * h, 9.5 * h)]
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.02), influence=pdx.Linear(), horizon=3 * h, density=1.0)
    model, local = pdx.Model(mat, grid, notch=notch), pdx.limit.LocalModel(mat, grid, crack=notch)
    model_cut, local_cut = np.asarray(model.bonds.cut()), np.asarray(local.bonds.cut())
    for d, o in enumerate(local.bonds.offsets):
        k = int(np.flatnonzero((model.offsets == o).all(axis=1))[0])
        np.testing.assert_array_equal(model_cut[k], local_cut[d])
    assert local_cut.sum() >= 2 * 10  # a link per column the notch spans (10 at least), seen from both ends
    if boundary == "periodic":
        for k, o in enumerate(model.offsets):
            reverse = int(np.flatnonzero((model.offsets == -o).all(axis=1))[0])
            np.testing.assert_array_equal(np.roll(model_cut[k], tuple(o), axis=(0, 1)), model_cut[reverse])


def test_diagnostics_refuse_a_loose_collar_and_bad_thresholds(small):
    """Without collar= on a dirichlet model the diagnostics refuse a field that is not at rest near the collar."""
    shifted = 0.5 * jnp.ones(small.grid.shape)  # the body moved rigidly: every bond into a resting collar is past critical
    collar = 0.5 * jnp.ones(small.padded_shape)
    for fn in (pdx.crack_length, pdx.damage, pdx.fracture.critical_bonds, pdx.lefm_energy):
        with pytest.raises(ValueError, match="collar is required"):
            fn(small, shifted)
        with pytest.raises(ValueError, match="u must have shape"):
            fn(small, shifted[:, 1:], collar=collar)
    # with the collar given, the rigid motion breaks nothing but the notch's bonds
    assert float(pdx.crack_length(small, shifted, collar=collar)) == pytest.approx(float(pdx.crack_length(small, 0 * shifted)))
    assert float(pdx.crack_length(small, 0 * shifted)) > 0  # the notch, with the collar really at rest
    P = pdx.damage(small, 0 * shifted)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="threshold"):
            scenes.crack_tip(small, P, origin=(0.0, 0.5), threshold=bad)
        with pytest.raises(ValueError, match="threshold"):
            scenes.path_deviation(small, np.asarray(P), line_y=0.5, x_from=0.0, threshold=bad)
