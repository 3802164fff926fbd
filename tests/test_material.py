import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, special

import peridax as pdx


def test_moments_are_exact():
    for p in [0, 1, 2, 3, 4.5]:
        assert float(pdx.Constant().moment(p)) == pytest.approx(1 / (p + 1), rel=1e-15)
        assert float(pdx.Linear().moment(p)) == pytest.approx(1 / (p + 1) - 1 / (p + 2), rel=1e-15)
        c = np.array([2.0, -1.0, 0.5])
        exact = sum(ck / (p + k + 1) for k, ck in enumerate(c))
        assert float(pdx.Polynomial(c).moment(p)) == pytest.approx(exact, rel=1e-15)


def test_influence_is_zero_outside_the_unit_interval():
    q = jnp.array([-0.5, 0.0, 0.5, 1.0, 1.5])
    np.testing.assert_array_equal(pdx.Linear()(q), [0.0, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_array_equal(pdx.Constant()(q), [0.0, 1.0, 1.0, 1.0, 0.0])
    assert float(pdx.Linear().extension(1.5)) == 0.0  # clipped, never negative


@pytest.mark.parametrize("coeffs", [[], [0.0], [1.0, -2.0], [float("nan")]])
def test_bad_polynomial(coeffs):
    with pytest.raises(ValueError, match="coeffs"):
        pdx.Polynomial(np.array(coeffs))


def material(influence=pdx.Linear(), horizon=0.05, density=2.0):  # noqa: B008 (an immutable eqx.Module, safe to share)
    return pdx.Material(potential=pdx.Exponential(fp0=3.0, finf=0.2), influence=influence, horizon=horizon, density=density)


def test_continuum_constants():
    mat = material()
    m2 = 1 / 3 - 1 / 4
    assert float(mat.shear_modulus) == pytest.approx(2 * math.pi * 3.0 * m2, rel=1e-15)
    assert float(mat.wave_speed) == pytest.approx(math.sqrt(2 * math.pi * 3.0 * m2 / 2.0), rel=1e-15)
    assert float(mat.energy_release_rate) == pytest.approx(4 * 0.2 * m2, rel=1e-15)
    r = 0.01
    assert float(mat.critical_stretch(r)) == pytest.approx(math.sqrt(r) * math.sqrt(0.2 / 6.0), rel=1e-15)


def _reference_dispersion(mat, k):
    """``rho w^2 = (8 pi f'(0) / eps^2) int_0^1 J(q) (1 - J0(k eps q)) dq`` by adaptive quadrature and scipy's J0."""
    eps, fp0, rho = float(mat.horizon), float(mat.potential.fp0), float(mat.density)
    val, _ = integrate.quad(
        lambda q: float(mat.influence(q)) * (1 - special.j0(k * eps * q)), 0, 1, limit=400, epsabs=0, epsrel=1e-13
    )
    return math.sqrt(8 * math.pi * fp0 * val / (eps**2 * rho))


@pytest.mark.parametrize("influence", [pdx.Constant(), pdx.Linear(), pdx.Polynomial(np.array([1.0, 0.0, -1.0]))])
def test_dispersion_matches_bessel_quadrature(influence):
    mat = material(influence)
    eps_k = np.array([0.3, 1.0, 3.0, 10.0, 30.0, 100.0])
    ours = np.asarray(mat.dispersion(eps_k / float(mat.horizon)))
    ref = np.array([_reference_dispersion(mat, x / float(mat.horizon)) for x in eps_k])
    np.testing.assert_allclose(ours, ref, rtol=1e-10)


def test_dispersion_small_wavenumber_limit():
    mat = material()
    for x in [1e-6, 1e-4, 1e-2]:
        k = x / float(mat.horizon)
        ratio = float(mat.dispersion(k) / (mat.wave_speed * k))
        # w^2 = G k^2 (1 - M_4/(16 M_2) (eps k)^2 + ...): the ratio's defect is O((eps k)^2)
        m2, m4 = 1 / 12, 1 / 5 - 1 / 6
        assert ratio == pytest.approx(math.sqrt(1 - m4 / (16 * m2) * x**2), rel=1e-11)


def test_gradients_flow_through_constants():
    def g(fp0, eps):
        mat = pdx.Material(potential=pdx.Exponential(fp0=fp0, finf=0.1), influence=pdx.Linear(), horizon=eps)
        return mat.dispersion(20.0) + mat.shear_modulus

    d = jax.grad(g, argnums=(0, 1))(2.0, 0.1)
    fd0 = (g(2.0 + 1e-6, 0.1) - g(2.0 - 1e-6, 0.1)) / 2e-6
    fd1 = (g(2.0, 0.1 + 1e-7) - g(2.0, 0.1 - 1e-7)) / 2e-7
    assert float(d[0]) == pytest.approx(float(fd0), rel=1e-7)
    assert float(d[1]) == pytest.approx(float(fd1), rel=1e-6)


@pytest.mark.parametrize(
    "name,kwargs",
    [
        ("horizon", dict(horizon=0.0)),
        ("horizon", dict(horizon=-1.0)),
        ("horizon", dict(horizon=float("nan"))),
        ("density", dict(density=0.0)),
        ("density", dict(density=-2.0)),
    ],
)
def test_bad_material(name, kwargs):
    with pytest.raises(ValueError, match=name):
        material(**{"horizon": 0.05, "density": 1.0, **kwargs})


def test_material_type_errors():
    with pytest.raises(TypeError, match="potential"):
        pdx.Material(potential=1.0, influence=pdx.Linear(), horizon=0.1)
    with pytest.raises(TypeError, match="influence"):
        pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=1.0), influence="linear", horizon=0.1)
