"""Crack set, length, tips and process zone of running cracks (docs/fracture.md, "Running cracks")."""

import math

import numpy as np
import pytest

import peridax as pdx


def _material(horizon):
    """G = 1 Pa, G_c = 0.01 J/m^2, rho = 1 kg/m^3: the continuum closed form of pdx.calibrate."""
    return pdx.calibrate(shear_modulus=1.0, energy_release_rate=0.01, horizon=horizon, density=1.0).material


N = 32  # nodes across H = 1: m = 3, eps = 3/32
BOX = (1.5, 1.0)


@pytest.fixture(scope="module")
def model():
    h = 1.0 / N
    grid = pdx.Grid((int(BOX[0] * N), N), h, boundary="dirichlet")
    return pdx.Model(_material(3 * h), grid)


def running_crack(model, tip, angle=0.0, radius=None, zone=1.0):
    """Field and collar of a crack from the left edge with the mode III tip field; process zone ~ ``zone * eps``."""
    G = float(model.shear_modulus)
    K = G * float(model.material.potential.rbar) * math.sqrt(2.0 * math.pi * zone)
    kw = {"tip": tip, "angle": angle, "radius": radius, "stress_intensity": K, "shear_modulus": G}
    u = pdx.fracture.mode_iii_crack_field(np.asarray(model.grid.coordinates()), **kw)
    g = pdx.fracture.mode_iii_crack_field(np.asarray(model.collar_coordinates()), **kw)
    return u, g, pdx.fracture.crack_path_length(model.grid.extent, tip=tip, angle=angle, radius=radius)


CASES = {"straight": ((1.0, 0.5), 0.0), "inclined 30": ((1.0, 0.6), math.radians(30.0))}


@pytest.mark.parametrize("name", CASES)
def test_running_crack_length_within_3_percent(model, name):
    tip, angle = CASES[name]
    u, g, exact = running_crack(model, tip, angle)
    cs = pdx.crack_set(model, u, collar=g)
    assert abs(cs.length / exact - 1.0) < 0.03  # measured: -0.6% straight, -1.9% at 30 deg (docs/fracture.md)
    # the field has a process zone, which the all-broken-bonds measure counts as crack:
    assert float(pdx.crack_length(model, u, collar=g)) / exact - 1.0 > 0.05
    # the crack set's tip may sit a face ahead of the LEFM tip, so a few nodes at the back of the
    # LEFM process zone fall outside the 2 eps disk around it (measured: 2 of 68 nodes, straight):
    assert cs.process_zone_area > 0 and cs.spots_area <= 0.05 * cs.process_zone_area
    assert len(cs.tips) == 1
    assert np.hypot(*(cs.tips[0] - np.asarray(tip))) <= 1.5 * model.grid.spacing  # a corner within a cell of the tip
    assert 0 < cs.process_zone_size[0] <= 2.0 * float(model.material.horizon)


def test_length_splits_crack_length_exactly(model):
    u, g, _ = running_crack(model, (1.0, 0.6), math.radians(30.0))
    cs = pdx.crack_set(model, u, collar=g)
    assert cs.length + cs.off_crack_length == pytest.approx(float(pdx.crack_length(model, u, collar=g)), rel=1e-6)
    assert np.array_equal(cs.crossing, cs.crossing & np.asarray(pdx.fracture.critical_bonds(model, u, collar=g)))


def test_a_torn_strip_beside_the_crack_is_not_a_second_crack(model):
    # one row of nodes just above a straight crack, 16 nodes behind the tip (more than the (eps/h)^2 = 9 of
    # a fragment), pulled off its upper neighbours by 1.5x the longest bond's critical stretch: every bond
    # across the strip's upper faces breaks, a second path of faces one spacing from the crack. At
    # finite eps the jump set holds one of them, the face of the larger jump along each normal within
    # eps: the crack set, its length and tips are those of the crack alone.
    u, g, _ = running_crack(model, (1.0, 0.5))
    crit = float(np.max(np.asarray(pdx.fracture.bond_critical_stretch(model))))
    torn = np.array(u)
    torn[6:22, N // 2] += 1.5 * crit * np.sign(torn[6:22, N // 2])
    clean, cs = pdx.crack_set(model, u, collar=g), pdx.crack_set(model, torn, collar=g)
    assert np.all(np.abs(torn[6:22, N // 2 + 1] - torn[6:22, N // 2]) > crit)  # the strip's upper faces past critical
    assert np.array_equal(cs.faces, clean.faces) and np.array_equal(cs.tips, clean.tips)
    assert cs.length == clean.length and cs.off_crack_length > clean.off_crack_length  # its broken bonds are off the crack


def test_two_cracks_two_tips(model):
    u1, g1, l1 = running_crack(model, (0.6, 0.5))
    u2, g2, _ = running_crack(model, (0.9, 0.5), angle=math.pi)  # from the right edge, towards -x
    cs = pdx.crack_set(model, u1 + u2, collar=g1 + g2)
    tips = cs.tips[np.argsort(cs.tips[:, 0])]
    assert tips.shape == (2, 2)
    assert np.allclose(tips, [[0.6, 0.5], [0.9, 0.5]], atol=1.5 * model.grid.spacing)
    assert cs.length / (l1 + 0.6) - 1.0 == pytest.approx(0.0, abs=0.03)  # the two paths: 0.6 m each


def test_notch_is_crack_set_and_periodic_step_has_no_tip():
    h = 1.0 / 24
    grid = pdx.Grid((48, 24), h, boundary="dirichlet")
    notched = pdx.Model(_material(3 * h), grid, notch=[[-h, 0.5], [0.75, 0.5]])
    zero = np.zeros(grid.shape)
    cs = pdx.crack_set(notched, zero)
    assert cs.off_crack_length == 0.0
    assert cs.length == pytest.approx(float(pdx.crack_length(notched, zero)), rel=1e-6)
    assert np.allclose(cs.tips, [[0.75, 0.5]])
    torus = pdx.Model(_material(3 * h), pdx.Grid((24, 24), h))
    u, length = pdx.fracture.periodic_step(torus.grid, (1, 0), 1.0)
    cs = pdx.crack_set(torus, u)
    assert cs.tips.shape == (0, 2)
    assert cs.length == pytest.approx(length, rel=0.01)  # Cauchy-Crofton angular rule at m = 3, 0 deg
    assert pdx.crack_set(torus, zero[:24]).length == 0.0


def test_track_tips_speed(model):
    """Tip moving at 0.5 m/s: the length's slope over the saves gives the speed."""
    t = np.linspace(0.0, 0.6, 13)
    fields = [running_crack(model, (0.5 + 0.5 * ti, 0.5)) for ti in t]
    u, g = np.stack([f[0] for f in fields]), np.stack([f[1] for f in fields])
    track = pdx.fracture.track_tips(
        model, u, t, collar=lambda ti, x: g[int(np.argmin(np.abs(t - ti)))], window=9, irreversible=False
    )
    inner = slice(4, -4)
    # the crack set grows by whole faces (h = 0.031 m, and up to one more face where nearest-neighbour
    # bonds ahead of the tip are broken) while the tip moves 0.8 h per save, so single 9-save slopes
    # scatter by up to ~2 h / (8 saves * 0.8 h) = 30%; over the run the slope is the speed:
    assert np.polyfit(t, track["length"], 1)[0] == pytest.approx(0.5, rel=0.03)
    assert np.allclose(track["speed"][inner], 0.5, rtol=0.3)
    assert np.all(track["tip_count"] == 1)
    assert np.allclose(track["tips"][:, 0, 0], 0.5 + 0.5 * t, atol=1.5 * model.grid.spacing)
    assert np.all(np.isfinite(track["length"])) and np.all(track["process_zone_area"] > 0)
    history = pdx.fracture.crack_history(
        model, u[:3], t[:3], collar=lambda ti, x: g[int(np.argmin(np.abs(t - ti)))], irreversible=False
    )
    assert set(history["units"]) == set(history) - {"units"} and history["units"]["speed"] == "m/s"
    assert np.array_equal(history["length"], track["length"][:3]) and history["tips"].shape == (3, 1, 2)


def test_crack_speed_is_the_windowed_least_squares_slope_and_exactly_zero_for_a_stopped_crack():
    t = np.linspace(0.0, 1.0, 11)
    length = 0.3 + 0.7 * t**2
    fitted = [np.polyfit(t[max(0, i - 2) : i + 3], length[max(0, i - 2) : i + 3], 1)[0] for i in range(len(t))]
    np.testing.assert_allclose(pdx.fracture.crack_speed(t, length), fitted, rtol=0, atol=1e-13)
    stopped = np.concatenate([length[:6], np.full(5, length[5])])  # grows, then stays at 0.475 m
    assert np.all(pdx.fracture.crack_speed(t, stopped)[-3:] == 0.0)  # not a round-off residue such as -1e-16


def test_bad_input(model):
    u, g, _ = running_crack(model, (1.0, 0.5))
    with pytest.raises(ValueError, match="u must have shape"):
        pdx.crack_set(model, u[:, :-1], collar=g)
    with pytest.raises(ValueError, match="collar must have shape"):
        pdx.crack_set(model, u, collar=g[1:])
    with pytest.raises(ValueError, match="collar is required"):
        pdx.crack_set(model, u)
    with pytest.raises(ValueError, match="finite"):
        pdx.crack_set(model, np.where(u > 0.1, np.nan, u), collar=g)
    with pytest.raises(ValueError, match="opening must be >= "):
        pdx.crack_set(model, u, collar=g, opening=0.3)
    with pytest.raises(ValueError, match="min_length"):
        pdx.crack_set(model, u, collar=g, min_length=-1.0)
    with pytest.raises(ValueError, match="min_length"):
        pdx.crack_set(model, u, collar=g, min_length=10.0)
    with pytest.raises(ValueError, match="process_radius"):
        pdx.crack_set(model, u, collar=g, process_radius=0.0)
    with pytest.raises(TypeError, match="model"):
        pdx.crack_set("model", u)
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        pdx.fracture.track_tips(model, np.stack([u, u]), [1.0, 1.0], collar=g, irreversible=False)
    with pytest.raises(ValueError, match="window must be odd"):
        pdx.fracture.track_tips(model, np.stack([u, u]), [0.0, 1.0], collar=g, window=4, irreversible=False)
    # at rest near the collar: collar=None is accepted on a dirichlet model
    assert pdx.crack_set(model, np.zeros(model.grid.shape)).length == 0.0
