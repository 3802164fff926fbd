import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import peridax as pdx
from peridax.model._stencil import build_stencil

N, H = 24, 1.0 / 24
POTENTIALS = [pdx.Exponential, pdx.Arctan, pdx.Rational]


def disk_mask(n):
    x = (np.arange(n) + 0.5) / n - 0.5
    return np.hypot(*np.meshgrid(x, x, indexing="ij")) < 0.42


LINEAR = pdx.Linear()  # an immutable eqx.Module, safe to share as a default


def make_model(
    potential=pdx.Exponential, boundary="periodic", mask=None, influence=LINEAR, m=3.0, n=N, quadrature="partial_area"
):
    mat = pdx.Material(potential=potential(fp0=1.3, finf=0.02), influence=influence, horizon=m / n, density=1.7)
    return pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, boundary=boundary, mask=mask), quadrature=quadrature)


@pytest.mark.parametrize(
    "potential,boundary,masked", list(itertools.product(POTENTIALS, pdx.model._grid.BOUNDARIES, [False, True]))
)
def test_force_is_minus_gradient_of_energy(potential, boundary, masked):
    model = make_model(potential, boundary, disk_mask(N) if masked else None)
    rbar = float(model.material.potential.rbar)
    key_u, key_c = jax.random.split(jax.random.key(7))
    # amplitudes straddle the critical stretch so both branches of f are exercised
    u = 3 * rbar * math.sqrt(H) * jax.random.normal(key_u, (N, N))
    collar = 3 * rbar * math.sqrt(H) * jax.random.normal(key_c, model.padded_shape) if boundary == "dirichlet" else None
    force = model.force(u, collar)
    minus_grad = -jax.grad(model.energy)(u, collar) / H**2
    scale = float(jnp.max(jnp.abs(force)))
    assert float(jnp.max(jnp.abs(force - minus_grad))) <= 1e-12 * scale
    if masked:
        assert float(jnp.max(jnp.abs(jnp.where(model.grid.mask, 0.0, force)))) == 0.0


@pytest.mark.parametrize("influence", [pdx.Constant(), pdx.Linear()])
@pytest.mark.parametrize("quadrature", ["partial_area", "full"])
def test_patch_test_quadratic_field(influence, quadrature):
    """For u = a x^2 (collar too), F = G_h Laplace(u) = 2 a G_h at every node of D, exactly."""
    model = make_model(boundary="dirichlet", influence=influence, quadrature=quadrature)
    a = 1e-7  # tiny: the softening of f' is ~ s fp0 / finf ~ 1e-12 here
    u = a * model.grid.coordinates()[..., 0] ** 2
    collar = a * model.collar_coordinates()[..., 0] ** 2
    force = model.force(u, collar)
    np.testing.assert_allclose(force, 2 * a * float(model.shear_modulus), rtol=1e-8)


def test_periodic_eigenmode_and_discrete_dispersion():
    model = make_model(n=32)
    x = model.grid.coordinates()
    for k_int in [(1, 0), (2, 3), (5, 5)]:
        k = 2 * math.pi * jnp.asarray(k_int, float)
        u = 1e-10 * jnp.sin(x @ k)  # linear regime: the softening s fp0 / finf is ~ 1e-16
        w_h = model.angular_frequency(k)
        expected = -model.material.density * w_h**2 * u
        np.testing.assert_allclose(model.force(u), expected, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(expected))))


def test_discrete_dispersion_converges_to_continuum_as_m_grows():
    eps, k = 0.1, 2 * math.pi * 2.0
    errors = []
    for m in [2, 4, 8, 16]:
        mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=1.0), influence=pdx.Linear(), horizon=eps)
        n = int(round(m / eps))
        model = pdx.Model(mat, pdx.Grid((n, n), eps / m))
        w_h = float(model.angular_frequency(jnp.array([k, 0.0])))
        errors.append(abs(w_h / float(mat.dispersion(k)) - 1))
    orders = [math.log2(a / b) for a, b in zip(errors[:-1], errors[1:])]
    print(f"\n|w_h/w - 1| for m = 2, 4, 8, 16: {errors}; measured orders {orders}")
    assert all(b < a for a, b in zip(errors[:-1], errors[1:]))
    assert np.mean(orders) > 1.5


@pytest.mark.parametrize("influence,M2", [(pdx.Constant(), 1 / 3), (pdx.Linear(), 1 / 12)])
def test_partial_area_shear_modulus_approaches_continuum(influence, M2):
    defects = []
    for m in [1, 2, 3, 4, 6, 8, 12]:
        st = build_stencil(m, "partial_area")
        J = np.asarray(influence.extension(st.length / m))
        defects.append(abs(np.sum(st.area * J * st.length) / (2 * math.pi * m**3 * M2) - 1))
    assert all(b < a for a, b in zip(defects[:-1], defects[1:])), defects


@pytest.mark.parametrize("m", [1.0, 2.5, 3.0, 7.3])
def test_partial_areas_tile_the_disk(m):
    st = build_stencil(m, "partial_area")
    # the centre cell lies inside the disk for m >= 1/sqrt(2), so the rest covers pi m^2 - 1
    assert np.sum(st.area) == pytest.approx(math.pi * m * m - 1.0, rel=1e-13)
    # brute force: area of cell ∩ disk by a 400 x 400 midpoint count on a few straddling cells
    t = (np.arange(400) + 0.5) / 400 - 0.5
    for o, a in list(zip(st.offsets, st.area))[:: max(1, len(st.area) // 12)]:
        xs, ys = np.meshgrid(o[0] + t, o[1] + t, indexing="ij")
        assert a == pytest.approx(np.mean(np.hypot(xs, ys) < m), abs=4e-3)


def test_discrete_constants_match_brute_force_crack_energy():
    """A step of height 1e4 on a periodic grid opens two straight cracks of length L along x."""
    for influence in [pdx.Constant(), pdx.Linear()]:
        model = make_model(influence=influence, n=32)
        y = model.grid.coordinates()[..., 1]
        u = jnp.where(y > 0.5, 1e4, 0.0)
        per_length = model.energy(u) / (2 * 1.0)
        assert float(per_length) == pytest.approx(float(model.energy_release_rate), rel=1e-12)
        # G_h from the same sums, by hand
        w = np.asarray(model.weights)
        G_h = 1.3 * np.sum(w * np.hypot(*model.offsets.T) * model.grid.spacing)
        assert float(model.shear_modulus) == pytest.approx(G_h, rel=1e-13)


def test_shear_modulus_is_what_a_linear_field_sees():
    """Energy of u = g . x per unit area in the bulk of a dirichlet body (collar = same field) is G_h |g|^2 / 2."""
    n = 24
    model = make_model(boundary="dirichlet", n=n)
    g = jnp.array([0.6, -0.8]) * 1e-7
    u = model.grid.coordinates() @ g
    collar = model.collar_coordinates() @ g
    # Energy of D ∪ C minus the pairs' double counting: each node of D carries h^2 sum_o w f,
    # so the energy per node of D is G_h |g|^2 / 2 times h^2 everywhere (a homogeneous field).
    per_node = model.energy(u, collar) / n**2
    # Pairs D-C are counted from the D end with weight 2: the total is sum over D nodes of h^2 sum_o w f
    # plus the same again for the D-C pairs; subtract the latter by brute force.
    U = model.bonds.padded(u, collar)
    extra = 0.0
    p = model.pad
    for k, o in enumerate(model.offsets):
        eta = U[p + o[0] : p + o[0] + n, p + o[1] : p + o[1] + n] - u
        in_collar = ~model.bonds.inside[p + o[0] : p + o[0] + n, p + o[1] : p + o[1] + n]
        extra += float(
            jnp.sum(jnp.where(in_collar, model.weights[k] * model.material.potential(eta**2 / (np.hypot(*o) * H)), 0.0))
        )
    bulk = (per_node - H**2 * extra / n**2) / H**2
    assert float(bulk) == pytest.approx(0.5 * float(model.shear_modulus) * float(g @ g), rel=1e-9)


def test_stable_time_step_is_the_linear_bound():
    model = make_model()
    dt = float(model.stable_time_step())
    # brute force: the discrete symbol on a fine grid of the Brillouin zone never exceeds (2/dt)^2
    k1 = np.linspace(-math.pi / H, math.pi / H, 201)
    kx, ky = np.meshgrid(k1, k1, indexing="ij")
    w = model.angular_frequency(jnp.stack([kx.ravel(), ky.ravel()], -1))
    assert float(jnp.max(w)) <= 2 / dt * (1 + 1e-12)
    assert float(jnp.max(w)) >= 2 / dt * (1 - 1e-3)
    # stiffer material, smaller step
    stiffer = pdx.Model(
        pdx.Material(potential=pdx.Exponential(fp0=5.2, finf=0.02), influence=pdx.Linear(), horizon=3 / N, density=1.7),
        model.grid,
    )
    assert float(stiffer.stable_time_step()) == pytest.approx(dt / 2, rel=1e-12)


def _partial_area_ratio_by_subsampling(m: float, J, sub: int = 400) -> float:
    """``G_h / G`` of the partial-area rule at ``m = eps / h``, computed from scratch.

    ``G_h / G = sum_o a_o J(|o| / m) |o| / (2 pi m^3 M_2)``, ``a_o`` the area (units of h^2) of the
    cell of ``o`` inside the disk of radius ``m``, here the fraction of ``sub^2`` midpoints of the cell
    inside it; ``M_2 = int_0^1 q^2 J(q) dq`` by adaptive quadrature (so ``G = 2 pi f'(0) M_2``).
    """
    s = (np.arange(sub) + 0.5) / sub - 0.5
    X, Y = np.meshgrid(s, s, indexing="ij")
    reach = math.ceil(m + 1)
    total = 0.0
    for ox, oy in itertools.product(range(-reach, reach + 1), repeat=2):
        if (ox, oy) != (0, 0):
            area = np.count_nonzero(np.hypot(ox + X, oy + Y) < m) / sub**2
            total += area * J(math.hypot(ox, oy) / m) * math.hypot(ox, oy)
    m2 = scipy.integrate.quad(lambda q: q * q * J(q), 0.0, 1.0, epsabs=1e-14)[0]
    return total / (2 * math.pi * m**3 * m2)


@pytest.mark.parametrize(
    "influence,J,readme", [(pdx.Constant(), lambda q: 1.0, 1.0139), (pdx.Linear(), lambda q: max(1.0 - q, 0.0), 0.9427)]
)
def test_quadrature_table_of_the_readme(influence, J, readme):
    """Partial area, m = 3: the Model's G_h over a direct quadrature of G = 2 pi f'(0) M_2 is the sub-sampled
    cell-area rule's ratio, and the README's figure."""
    model = make_model(influence=influence, m=3.0, quadrature="partial_area")
    fp0 = float(model.material.potential.fp0)
    m2 = scipy.integrate.quad(lambda q: q * q * J(q), 0.0, 1.0, epsabs=1e-14)[0]
    ratio = float(model.shear_modulus) / (2 * math.pi * fp0 * m2)
    # 400^2 midpoints per cell: the disk's edge crosses ~2 pi m 400 sub-cells, whose errors largely cancel (< 1e-5 seen)
    assert ratio == pytest.approx(_partial_area_ratio_by_subsampling(3.0, J), rel=1e-4)
    assert ratio == pytest.approx(readme, abs=1e-4)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(boundary="neumann"), "boundary"),
        (dict(quadrature="gauss"), "quadrature"),
        (dict(m=0.5), "horizon must be >= spacing"),
        (dict(m=30.0), "horizon must be smaller"),
    ],
)
def test_bad_model(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_model(**kwargs)


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(shape=(1, 10), spacing=0.1), ValueError, r"shape\[0\]"),
        (dict(shape=(10,), spacing=0.1), ValueError, "shape"),
        (dict(shape=(10, 10), spacing=0.0), ValueError, "spacing"),
        (dict(shape=(10, 10), spacing=-1.0), ValueError, "spacing"),
        (dict(shape=(10, 10), spacing=0.1, mask=np.zeros((10, 10), bool)), ValueError, "mask"),
        (dict(shape=(10, 10), spacing=0.1, mask=np.ones((9, 10), bool)), ValueError, "mask"),
        (dict(shape=(10, 10), spacing=0.1, mask=np.ones((10, 10))), TypeError, "mask"),
    ],
)
def test_bad_grid(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        pdx.Grid(**kwargs)


def test_linear_influence_at_m_equal_one_is_refused():
    with pytest.raises(ValueError, match="no bond"):
        make_model(m=1.0)


def test_huge_grid_is_refused_before_allocating():
    """A 10^6 x 10^6 grid (10^12 nodes) is refused with the estimate, the machine's memory and the shape."""
    grid = pdx.Grid((10**6,) * 2, 1e-6)
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.02), influence=pdx.Linear(), horizon=3e-6, density=1.0)
    with pytest.raises(
        ValueError, match=r"grid shape \(1000000, 1000000\) .* needs about .* GiB, more than this machine.s memory .* GiB"
    ):
        pdx.Model(mat, grid)


def test_memory_check_refuses_exactly_past_the_estimate():
    """The refusal threshold is the estimate itself: refused at one byte less, accepted at it."""
    from peridax.model import _memory

    grid = pdx.Grid((30, 20), 0.1)
    need = _memory.model_memory(grid, 28, 3, cut=True)
    assert need == (36 * 26) * (8 * _memory.MODEL_FIELDS + 3) + 28 * 600 + 16 * 600
    _memory.check_model_memory(grid, 28, 3, cut=True, memory=need)
    with pytest.raises(ValueError, match=r"grid shape \(30, 20\) .* more than the memory given .*; use a coarser grid"):
        _memory.check_model_memory(grid, 28, 3, cut=True, memory=need - 1)
    assert _memory.host_memory("MemTotal") > 0


def test_notch_is_an_array_leaf_stacked_by_vmap():
    """The notch's per-bond field is a pytree leaf (passed at run time), and models with it stack and vmap."""
    from peridax.batch import _sweep as _sweep

    mat = pdx.Material(potential=pdx.Exponential(fp0=1.3, finf=0.02), influence=pdx.Linear(), horizon=3 / N, density=1.7)
    grid = pdx.Grid((N, N), 1.0 / N, boundary="dirichlet")
    models = [pdx.Model(mat, grid, notch=[(-0.1, y), (0.5, y)]) for y in (0.3, 0.6)]
    assert any(leaf is models[0].bonds.intact for leaf in jax.tree.leaves(models[0]))
    u = jax.random.normal(jax.random.key(1), grid.shape) * 1e-3
    stacked = _sweep.stack_models(models)
    forces = jax.jit(jax.vmap(lambda m: m.force(u)))(stacked)
    for model, force in zip(models, forces):
        np.testing.assert_array_equal(force, jax.jit(lambda m: m.force(u))(model))
    assert not np.array_equal(forces[0], forces[1])
