"""Fracture diagnostics: damage, nucleation, crack length, LEFM energy, opened-crack energy, notch (docs/physics.md §3-4)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.fracture._diagnostics import _crofton_weights

N = 24


def _material(n, m=3.0, influence=None):
    return pdx.Material(
        potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=influence or pdx.Linear(), horizon=m / n, density=1.0
    )


@pytest.fixture(scope="module")
def periodic():
    return pdx.Model(_material(N), pdx.Grid((N, N), 1.0 / N, boundary="periodic"))


@pytest.fixture(scope="module")
def dirichlet():
    return pdx.Model(_material(N, influence=pdx.Constant()), pdx.Grid((N, N), 1.0 / N, boundary="dirichlet"))


@pytest.fixture(scope="module")
def free_masked():
    x = (np.arange(N) + 0.5) / N
    X, Y = np.meshgrid(x, x, indexing="ij")
    mask = np.hypot(X - 0.5, Y - 0.5) > 0.2
    return pdx.Model(_material(N), pdx.Grid((N, N), 1.0 / N, boundary="free", mask=mask))


def _neighbour(model, U, collar, i, j, o):
    """Brute-force neighbour value of node (i, j) at offset o, or None when the bond does not exist."""
    nx, ny = model.grid.shape
    a, b = i + o[0], j + o[1]
    kind = model.grid.boundary
    if kind == "periodic":
        a, b = a % nx, b % ny
        return U[a, b] if model.grid.mask[a, b] else None
    inside = 0 <= a < nx and 0 <= b < ny and model.grid.mask[a, b]
    if inside:
        return U[a, b]
    if kind == "free":
        return None
    return collar[a + model.pad, b + model.pad]


def _critical_field(model, key, scale):
    """A random field whose bonds straddle the critical stretch."""
    return scale * float(model.material.potential.rbar) * math.sqrt(model.grid.spacing) * jax.random.normal(key, model.grid.shape)


def _brute_damage(model, u, collar):
    eps, rbar, h = float(model.material.horizon), float(model.material.potential.rbar), model.grid.spacing
    U = np.asarray(u)
    c = (
        np.asarray(model.area)
        * (model.bond_length / eps)
        * np.asarray(model.material.influence.extension(model.bond_length / eps))
    )
    P = np.zeros(model.grid.shape)
    for i in range(model.grid.shape[0]):
        for j in range(model.grid.shape[1]):
            if not model.grid.mask[i, j]:
                continue
            for k, o in enumerate(model.offsets):
                v = _neighbour(model, U, collar, i, j, o)
                if v is not None and abs(v - U[i, j]) > math.sqrt(np.hypot(*o) * h) * rbar:
                    P[i, j] += c[k]
    return P / c.sum()


@pytest.mark.parametrize("which", ["periodic", "dirichlet", "free_masked"])
def test_damage_matches_brute_force(which, request):
    model = request.getfixturevalue(which)
    u = _critical_field(model, jax.random.PRNGKey(1), 0.6)
    collar = None
    if model.grid.boundary == "dirichlet":
        collar = (
            0.3
            * float(model.material.potential.rbar)
            * np.sin(np.arange(np.prod(model.padded_shape))).reshape(model.padded_shape)
        )
    P = pdx.damage(model, u, collar=collar)
    expected = _brute_damage(model, u, collar if collar is not None else np.zeros(model.padded_shape))
    assert 0.05 < P.max() < 1 and P.min() == 0
    np.testing.assert_allclose(np.asarray(P), expected, rtol=0, atol=1e-13)


def test_damage_zero_below_critical_and_one_when_isolated(periodic):
    model = periodic
    small = _critical_field(model, jax.random.PRNGKey(3), 0.05)
    assert int(pdx.fracture.critical_count(model, small).max()) == 0
    assert float(jnp.max(pdx.damage(model, small))) == 0.0
    spike = jnp.zeros(model.grid.shape).at[5, 7].set(10.0)
    P = pdx.damage(model, spike)
    assert float(P[5, 7]) == pytest.approx(1.0, abs=1e-14)
    assert int(pdx.fracture.critical_count(model, spike)[5, 7]) == len(model.offsets)


def test_damage_of_opened_crack_both_sides_within_horizon(periodic):
    """A fully opened step: P > 0 exactly at nodes within the stencil's reach of the crack, equal on both sides."""
    model = periodic
    u, _ = pdx.fracture.periodic_step(model.grid, (1, 0), 1e3)  # cracks between rows N/2 - 1, N/2 and N - 1, 0
    P = np.asarray(pdx.damage(model, u))
    reach = int(np.abs(model.offsets[np.asarray(model.weights) > 0, 1]).max())  # bonds with J > 0
    profile = P[0]
    for d in range(N // 4):  # node at distance (d + 1/2) h below and above the crack at y = N/2
        below, above = profile[N // 2 - 1 - d], profile[N // 2 + d]
        assert below == pytest.approx(above, abs=1e-14)
        assert (below > 0) == (d < reach)
    assert np.ptp(P, axis=0).max() < 1e-14  # invariant along the crack
    # the value is the weighted share of the disk beyond the crack: 1/2 at most
    assert 0.3 < profile[N // 2] <= 0.5


def _brute_nucleation(model, u, angles):
    """The formula as written: for xi . nu_perp > 0 the bond to x + eps xi, otherwise u(x) - u(x - eps xi)."""
    eps, h = float(model.material.horizon), model.grid.spacing
    pot = model.material.potential
    U = np.asarray(u)
    area = np.asarray(model.area)
    J = np.asarray(model.material.influence.extension(model.bond_length / eps))
    A = np.zeros((len(angles),) + U.shape)
    for d, th in enumerate(angles):
        nperp = np.array([-math.sin(th), math.cos(th)])
        for k, o in enumerate(model.offsets):
            r = np.hypot(*o) * h
            if o @ nperp > 1e-9 * np.hypot(*o):
                eta = np.roll(U, (-o[0], -o[1]), axis=(0, 1)) - U  # u(x + o h) - u(x)
            else:
                eta = U - np.roll(U, (o[0], o[1]), axis=(0, 1))  # u(x) - u(x - o h)
            s = eta * eta / r
            w2 = 2.0 / (eps**4 * (r / eps)) * J[k] * (np.asarray(pot.d1(s)) + 2 * s * np.asarray(pot.d2(s)))
            A[d] += -0.5 * eps**2 * w2 * area[k] * h * h / eps**2
    return A


def test_nucleation_matches_brute_force(periodic):
    model = periodic
    u = _critical_field(model, jax.random.PRNGKey(4), 0.7)
    angles = np.array([0.0, 0.4, math.pi / 2, 2.0, math.pi, 4.1])
    nuc = pdx.nucleation(model, u, directions=angles)
    np.testing.assert_allclose(
        np.asarray(nuc.a), _brute_nucleation(model, u, angles), rtol=1e-12, atol=1e-12 * float(jnp.abs(nuc.a).max())
    )
    best = np.argmax(np.asarray(nuc.a), axis=0)
    np.testing.assert_allclose(np.asarray(nuc.direction), np.stack([np.cos(angles[best]), np.sin(angles[best])], -1))
    assert bool(jnp.any(nuc.can_nucleate)) and not bool(jnp.all(nuc.can_nucleate))
    np.testing.assert_array_equal(np.asarray(nuc.can_nucleate), np.asarray(nuc.a_max) > 0)


def test_nucleation_negative_without_critical_bonds(periodic):
    model = periodic
    u = _critical_field(model, jax.random.PRNGKey(5), 0.1)
    assert int(pdx.fracture.critical_count(model, u).max()) == 0
    nuc = pdx.nucleation(model, u, directions=36)
    assert float(jnp.max(nuc.a)) < 0 and not bool(jnp.any(nuc.can_nucleate))


@pytest.mark.parametrize("strain", [0.2, 3.0])  # below, and past critical stretch for the bonds along the strain
def test_nucleation_is_isotropic_for_a_linear_field(strain):
    """Identity: every half disk holds half of each pair ``o, -o`` and ``W''`` is even, so for a
    linear field (the same ``eta_o`` at every node) ``A_nu`` is one value for all ``nu``. The
    maximizing direction of a smooth field is set by the O(eps) variation of its strain only."""
    n = 16
    model = pdx.Model(_material(n), pdx.Grid((n, n), 1.0 / n, boundary="dirichlet"))
    x = model.grid.coordinates()
    g = strain * float(model.material.potential.rbar) / math.sqrt(model.bond_length.max()) * np.array([0.6, 0.8])
    u = x @ g
    nuc = pdx.nucleation(model, u, directions=72, collar=model.collar_coordinates() @ g)
    a = np.asarray(nuc.a)
    np.testing.assert_allclose(a, np.broadcast_to(a[:1], a.shape), rtol=1e-12, atol=1e-12 * np.abs(a).max())
    assert (int(pdx.fracture.critical_count(model, u, collar=model.collar_coordinates() @ g).max()) > 0) == (
        strain > 1
    )  # both branches of W''


@pytest.mark.parametrize("direction", [(1, 0), (0, 1), (1, 1), (-1, 1)])
def test_nucleation_direction_along_the_critical_line(periodic, direction):
    """Critically stretched bonds across one line: the most unstable direction is along it (within 360/72 deg)."""
    model = periodic
    rbar = float(model.material.potential.rbar)
    jump = rbar * math.sqrt(2.0 * model.bond_length.max())  # every crossing bond well past its inflection
    u, _ = pdx.fracture.periodic_step(model.grid, direction, jump)
    nuc = pdx.nucleation(model, u, directions=72)
    t = np.array(direction, float) / np.hypot(*direction)
    near = np.asarray(pdx.damage(model, u)) >= 0.9 * float(pdx.damage(model, u).max())  # nodes next to the crack
    nu = np.asarray(nuc.direction)[near]
    assert near.sum() >= N
    assert np.all(np.abs(nu[:, 0] * t[1] - nu[:, 1] * t[0]) <= math.sin(math.radians(2.5)) + 1e-12)
    assert float(nuc.a_max[near].min()) > float(nuc.a_max[~near].max())  # the most unstable nodes border the line


@pytest.fixture(scope="module")
def fine():
    n = 256
    return pdx.Model(_material(n), pdx.Grid((n, n), 1.0 / n, boundary="dirichlet"))


def _jump(model):
    return 2.5 * float(model.material.potential.rbar) * math.sqrt(model.bond_length.max())  # well past critical


@pytest.mark.slow
@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 60.0])
def test_crack_length_straight(fine, angle):
    a = math.radians(angle)
    half = 0.25 * np.array([math.cos(a), math.sin(a)])
    u = pdx.fracture.crack_opening(fine.grid, [np.array([0.5, 0.5]) - half, np.array([0.5, 0.5]) + half], _jump(fine))
    assert float(pdx.crack_length(fine, u)) == pytest.approx(0.5, rel=0.03)


@pytest.mark.slow
def test_crack_length_arc(fine):
    theta = np.linspace(0.2, 2.6, 97)
    pts = np.stack([0.5 + 0.3 * np.cos(theta), 0.35 + 0.3 * np.sin(theta)], 1)
    u = pdx.fracture.crack_opening(fine.grid, pts, _jump(fine))
    assert float(pdx.crack_length(fine, u)) == pytest.approx(0.3 * 2.4, rel=0.03)


def test_crofton_rule_integrates_projections():
    """sum_o c_o |o . n| / h = 1 up to the angular rule's error, which shrinks as m grows."""
    worst = []
    for m in (2.0, 3.0, 5.0, 8.0):
        offsets = pdx.Model(_material(64, m), pdx.Grid((64, 64), 1.0 / 64)).offsets
        c = _crofton_weights(offsets, 1.0)
        phi = np.linspace(0, math.pi, 721)
        est = np.abs(offsets @ np.stack([-np.sin(phi), np.cos(phi)])).T @ c
        worst.append(np.abs(est - 1).max())
    assert worst[1] < 0.015
    assert all(b < a for a, b in zip(worst, worst[1:]))


@pytest.mark.parametrize("direction", [(1, 0), (1, 1), (2, 1), (-1, 3)])
@pytest.mark.parametrize("jump", [0.02, 1e4])
def test_opened_crack_energy_is_exact_for_a_step(periodic, direction, jump):
    u, length = pdx.fracture.periodic_step(periodic.grid, direction, jump)
    per_length = pdx.fracture.opened_crack_energy(periodic, math.atan2(direction[1], direction[0]), jump)
    assert float(periodic.energy(u)) / length == pytest.approx(float(per_length), rel=1e-12)


def test_opened_crack_energy_tends_to_discrete_release_rate(periodic):
    assert float(pdx.fracture.opened_crack_energy(periodic, 0.0, jnp.inf)) == pytest.approx(
        float(periodic.energy_release_rate), rel=1e-14
    )
    g = jax.grad(pdx.fracture.opened_crack_energy, argnums=2)(periodic, 0.3, 0.01)
    assert float(g) > 0


def test_lefm_energy_of_smooth_field_and_of_opened_crack(periodic):
    model = periodic
    x = model.grid.coordinates()
    u = 1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) * jnp.cos(2 * jnp.pi * x[..., 1])
    exact = 0.5 * float(model.shear_modulus) * (1e-3 * 2 * math.pi) ** 2 * 0.5  # (G/2) int |grad u|^2
    assert float(pdx.lefm_energy(model, u)) == pytest.approx(exact, rel=3 * (math.pi / N) ** 2)
    step, length = pdx.fracture.periodic_step(model.grid, (1, 0), 1e3)
    lefm = float(pdx.lefm_energy(model, step))
    assert lefm == pytest.approx(float(model.energy_release_rate * pdx.crack_length(model, step)), rel=1e-12)  # no bulk term
    assert lefm == pytest.approx(float(model.energy_release_rate) * length, rel=0.015)  # Crofton's angular rule


def test_unstable_neighborhoods_threshold(periodic):
    model = periodic
    u, _ = pdx.fracture.periodic_step(model.grid, (1, 0), 1e3)
    P = pdx.damage(model, u)
    L = 1.0
    expected = np.asarray(P) > math.sqrt(float(model.material.horizon) / L)
    np.testing.assert_array_equal(np.asarray(pdx.unstable_neighborhoods(model, u, reference_length=L)), expected)
    assert float(pdx.fracture.unstable_area(model, u, reference_length=L)) == pytest.approx(expected.sum() / N**2)
    assert expected.sum() > 0


def test_diagnostics_are_traceable(periodic):
    u = _critical_field(periodic, jax.random.PRNGKey(6), 0.6)
    f = jax.jit(lambda v: (pdx.damage(periodic, v), pdx.crack_length(periodic, v)))
    P, L = f(u)
    np.testing.assert_allclose(np.asarray(P), np.asarray(pdx.damage(periodic, u)))
    batch = jax.vmap(lambda v: pdx.crack_length(periodic, v))(jnp.stack([u, 2 * u]))
    assert float(batch[0]) == pytest.approx(float(L)) and float(batch[1]) >= float(L)
    g = jax.grad(lambda v: pdx.lefm_energy(periodic, v))(1e-3 * u)
    assert np.all(np.isfinite(np.asarray(g)))


# -- geometric notch ----------------------------------------------------------


@pytest.mark.parametrize("boundary", ["periodic", "dirichlet", "free"])
def test_notch_cuts_symmetric_and_keeps_force_a_gradient(boundary):
    grid = pdx.Grid((N, N), 1.0 / N, boundary=boundary)
    model = pdx.Model(_material(N), grid, notch=[[-0.1, 0.5], [0.5, 0.5], [0.5 + 2.0 / N, 0.5 + 3.0 / N]])
    plain = pdx.Model(_material(N), grid)
    u = _critical_field(model, jax.random.PRNGKey(7), 0.5)
    # the force and the energy's gradient as one program (op by op, the gradient's loop compiles piece by piece)
    f, g = jax.jit(lambda mo, v: (mo.force(v), -jax.grad(mo.energy)(v) / grid.cell_area))(model, u)
    np.testing.assert_allclose(np.asarray(f), np.asarray(g), rtol=0, atol=1e-12 * float(jnp.abs(f).max()))
    assert float(jnp.abs(f - plain.force(u)).max()) > 0
    # cut bonds count as broken: a field below critical shows the notch
    P = pdx.damage(model, 1e-3 * u)
    assert (
        float(P[N // 4, N // 2]) > 0.3 and float(P[N // 4, N // 2 - 5]) == 0 and float(jnp.max(pdx.damage(plain, 1e-3 * u))) == 0
    )


def test_notch_along_x_costs_the_discrete_release_rate():
    """Removing the bonds across a full-width line on a periodic grid removes the opened-crack energy of a step."""
    grid = pdx.Grid((N, N), 1.0 / N, boundary="periodic")
    plain = pdx.Model(_material(N), grid)
    cut = pdx.Model(_material(N), grid, notch=[[-0.1, 0.5], [1.1, 0.5]])
    step = jnp.where(grid.coordinates()[..., 1] > 0.5, 1.0, 0.0)
    # step has cracks at y = 0.5 (cut) and y = 0 (intact): the notched energy keeps only the latter
    e_plain, e_cut = float(plain.energy(1e3 * step)), float(cut.energy(1e3 * step))
    assert e_plain - e_cut == pytest.approx(float(plain.energy_release_rate) * 1.0, rel=1e-9)


# -- bad input ----------------------------------------------------------------


def test_bad_input(periodic):
    u = jnp.zeros(periodic.grid.shape)
    with pytest.raises(ValueError, match="directions"):
        pdx.nucleation(periodic, u, directions=0)
    with pytest.raises(ValueError, match="directions"):
        pdx.nucleation(periodic, u, directions=[])
    with pytest.raises(ValueError, match="reference_length"):
        pdx.unstable_neighborhoods(periodic, u, reference_length=0.0)
    with pytest.raises(ValueError, match="reference_length"):
        pdx.fracture.unstable_area(periodic, u, reference_length=-1.0)
    with pytest.raises(ValueError, match="u must have shape"):
        pdx.damage(periodic, jnp.zeros((N, N + 1)))
    with pytest.raises(ValueError, match="history must have shape"):
        pdx.damage(periodic, u, history=jnp.zeros((3, N, N)))
    with pytest.raises(TypeError, match="model"):
        pdx.crack_length("model", u)
    grid = periodic.grid
    with pytest.raises(ValueError, match="cross the body"):
        pdx.Model(periodic.material, grid, notch=[[2.0, 2.0], [3.0, 2.0]])
    with pytest.raises(ValueError, match="zero length"):
        pdx.Model(periodic.material, grid, notch=[[0.2, 0.5], [0.2, 0.5]])
    with pytest.raises(ValueError, match="inside the body"):
        pdx.fracture.crack_opening(grid, [[2.0, 2.0], [3.0, 2.0]], 1.0)
    with pytest.raises(ValueError, match="coprime"):
        pdx.fracture.periodic_step(grid, (2, 2), 1.0)
