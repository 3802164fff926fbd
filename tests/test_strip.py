"""Griffith threshold of the discrete fixed-grip strip, and the notched strip scene (docs/fracture.md)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx


def _material(eps):
    return pdx.calibrate(
        shear_modulus=1.0, wave_speed=1.0, energy_release_rate=0.01, horizon=eps, potential="exponential", influence="linear"
    ).material


def _strip_model(n, m=3, quadrature="partial_area", boundary="dirichlet"):
    return pdx.Model(_material(m / n), pdx.Grid((8, n), 1.0 / n, boundary=boundary), quadrature)


@pytest.fixture(scope="module")
def thresholds():
    return {n: pdx.fracture.strip_threshold(_strip_model(n)) for n in (12, 24, 48)}


def test_energy_per_length_is_the_models_energy_difference():
    # e = (PD_h[n_x + 1 columns] - PD_h[n_x columns]) / h for an x-invariant field, any n_x >= p: the collar convention
    n, U = 12, 0.07
    model = _strip_model(n)
    column = jnp.asarray(np.random.default_rng(0).uniform(-U, U, n))
    energies = []
    for nx in (model.pad + 2, model.pad + 3):
        wide = pdx.Model(model.material, pdx.Grid((nx, n), model.grid.spacing, boundary="dirichlet"))
        padded = jnp.concatenate([-U * jnp.ones(wide.pad), column, U * jnp.ones(wide.pad)])
        energies.append(wide.energy(jnp.broadcast_to(column, wide.grid.shape), jnp.broadcast_to(padded, wide.padded_shape)))
    expected = (energies[1] - energies[0]) / model.grid.spacing
    assert float(pdx.fracture.strip_energy(model, U, column)) == pytest.approx(float(expected), rel=1e-12)


def test_threshold_equation_holds_to_round_off(thresholds):
    r, model = thresholds[24], _strip_model(24)
    U = r["load"]
    e0 = float(pdx.fracture.strip_energy(model, U, jnp.asarray(r["uncracked"])))
    ec = float(pdx.fracture.strip_energy(model, U, jnp.asarray(r["cracked"])))
    assert abs(e0 - ec) <= 1e-13 * ec
    assert abs(r["threshold_residual"]) <= 1e-13
    for column in (r["uncracked"], r["cracked"]):  # both are equilibria: de/du = 0 (force per node ~ e / h)
        grad = np.asarray(jax.grad(pdx.fracture.strip_energy, argnums=2)(model, U, jnp.asarray(column)))
        assert np.max(np.abs(grad)) <= 1e-12 * ec / model.grid.spacing
    # the opened crack's bonds across the midline hold f(4 U^2 / r) ~ f_inf: E_c = G_c,h to 1e-6 here, and
    # their remaining pull f'(4 U^2 / r) moves the faces by ~1e-5 U off the rigid shear (measured 8e-6 at the midline)
    assert ec == pytest.approx(r["G_c_h"], rel=1e-6)
    assert np.all(np.abs(r["cracked"]) == pytest.approx(U, rel=1e-4))


def test_threshold_tends_to_griffith_at_first_order(thresholds):
    # G0,h / G_c,h - 1 is the collar's boundary layer and f's concavity, both O(eps / H): order 1 in eps / H
    err = [thresholds[n]["G0_h"] / thresholds[n]["G_c_h"] - 1 for n in (12, 24, 48)]
    assert err[0] > err[1] > err[2] > 0
    orders = [math.log2(a / b) for a, b in zip(err[:-1], err[1:])]
    assert all(0.9 < p < 1.1 for p in orders), orders
    # the continuum release rate at the discrete threshold tends to G_c,h G / (G_h G_c), a constant of m and the quadrature
    r = thresholds[48]
    limit = r["G_c_h"] * r["G"] / (r["G_h"] * r["G_c"])
    assert r["G0"] / r["G_c"] / limit == pytest.approx(r["G0_h"] / r["G_c_h"], rel=1e-12)


def test_bad_strips_are_refused():
    with pytest.raises(TypeError, match="model must be a peridax.Model"):
        pdx.fracture.strip_threshold("strip")
    with pytest.raises(ValueError, match="model.grid must be an unmasked dirichlet grid.*'periodic'"):
        pdx.fracture.strip_threshold(_strip_model(12, boundary="periodic"))
    with pytest.raises(ValueError, match=r"model.grid.shape\[1\] must be even.*13"):
        pdx.fracture.strip_threshold(pdx.Model(_material(3 / 13), pdx.Grid((8, 13), 1 / 13, boundary="dirichlet")))
    with pytest.raises(ValueError, match="no stable equilibrium.*model.grid.shape"):
        pdx.fracture.strip_threshold(_strip_model(8, m=3.9))
    with pytest.raises(ValueError, match="load must be"):
        pdx.fracture.notched_strip(_material(0.25), nodes=12, load=-1.0)
    with pytest.raises(ValueError, match=r"notch_length must be in \(0, length = 4.0\), got 5.0"):
        pdx.fracture.notched_strip(_material(0.25), nodes=12, notch_length=5.0)


def test_notched_strip_scene():
    model, collar, threshold = pdx.fracture.notched_strip(
        _material(0.25), nodes=12, length=2.0, notch_length=0.5 + 1 / 84, load=1.01
    )
    h, H = model.grid.spacing, 1.0
    x = np.asarray(model.collar_coordinates())
    U = 1.01 * threshold["load"]
    g_end, g_mid = np.asarray(collar(1e3, x)), np.asarray(collar(9.5 / 2, x))
    assert np.allclose(g_mid, 0.5 * g_end, rtol=0, atol=1e-15)  # the smooth ramp is half-way at ramp_time / 2
    top, bottom, left = x[..., 1] > H, x[..., 1] < 0, (x[..., 0] < 0) & (x[..., 1] > 0) & (x[..., 1] < H)
    assert np.all(g_end[top] == pytest.approx(U)) and np.all(g_end[bottom] == pytest.approx(-U))
    assert np.all(g_end[left] == pytest.approx(U * np.sign(x[left][:, 1] - 0.5)))
    right = g_end[-1, model.pad : -model.pad]
    assert right == pytest.approx(1.01 * threshold["uncracked"], rel=1e-12)
    # the notch cuts exactly the bonds that cross y = H/2 left of x = notch_length (from the left collar on)
    cut = np.asarray(model.bonds.cut())
    xy = np.asarray(model.grid.coordinates())
    o = model.offsets * h
    far = xy[None] + o[:, None, None, :]
    crosses = (xy[None, ..., 1] - 0.5) * (far[..., 1] - 0.5) < 0
    t = (0.5 - xy[None, ..., 1]) / np.where(crosses, far[..., 1] - xy[None, ..., 1], 1.0)
    x_cross = xy[None, ..., 0] + t * (far[..., 0] - xy[None, ..., 0])
    assert np.array_equal(cut, crosses & (x_cross < 0.5 + 1 / 84))  # the tip off every crossing point


def _onset_growth(n, loads):
    """Crack-set growth (m) of the notched strip (length 3, notch to x = 1) at each of ``loads`` (in U_c,h), n nodes
    across, one save per s: the loads differ only in the collar's peak, an array, so the runs share one compile."""
    model, collar, _ = pdx.fracture.notched_strip(_material(3 / n), nodes=n, length=3.0, notch_length=1.0, load=loads[0])
    every = int(math.ceil(1.0 / (0.8 * float(model.stable_time_step()))))  # dt <= 0.8 of the stable step
    zero = jnp.zeros(model.grid.shape)
    growth = []
    for load in loads:
        load_collar = eqx.tree_at(lambda c: c.peak, collar, collar.peak * (load / loads[0]))
        run = {"dt": 1.0 / every, "steps": 15 * every, "save_every": every, "boundary_displacement": load_collar}
        sol = pdx.simulate(model, zero, zero, irreversible=True, **run)
        track = pdx.fracture.track_tips(model, sol.u, sol.t, collar=load_collar, irreversible=True)
        growth.append(track["length"] - track["length"][0])
    return np.asarray(sol.t), growth, float(model.material.horizon)


@pytest.mark.slow
def test_simulated_onset_brackets_the_derived_threshold():
    # n = 16 is the smallest resolution (even n) at which 1% below U_c,h the tip stops within 2 eps
    # of the notch (the process zone; at n = 8, 10, 12 it moves 2.3, 2.3, 2.0 eps before it stops)
    t, (below, above), eps = _onset_growth(16, (0.99, 1.01))
    hold = t >= 12.0  # the ramp ends at 9.5 s
    assert np.ptp(below[hold]) == 0 and 0 < below[-1] < 2 * eps  # the process zone forms, then nothing grows
    assert above[-1] > 1.0 and above[-1] - above[hold][0] > 0.5  # the crack runs on through the hold
