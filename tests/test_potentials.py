import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx

FAMILIES = [pdx.Exponential, pdx.Arctan, pdx.Rational]


@pytest.mark.parametrize("family", FAMILIES)
def test_shape_of_f(family):
    pot = family(fp0=2.0, finf=0.3)
    assert float(pot(0.0)) == 0.0
    assert float(pot.d1(0.0)) == pytest.approx(2.0, rel=1e-15)
    s = jnp.logspace(-6, 6, 200)
    assert jnp.all(jnp.diff(pot(s)) >= 0) and jnp.all(jnp.diff(pot(s))[:100] > 0) and jnp.all(pot(s) <= 0.3)
    assert jnp.all(pot.d2(s) <= 0) and jnp.all(pot.d2(s)[:100] < 0)  # concave
    assert float(pot(1e12)) == pytest.approx(0.3, rel=1e-5)


@pytest.mark.parametrize("family", FAMILIES)
def test_derivatives_match_autodiff(family):
    pot = family(fp0=1.7, finf=0.05)
    s = jnp.logspace(-5, 2, 64)
    d1 = jax.vmap(jax.grad(pot))(s)
    d2 = jax.vmap(jax.grad(jax.grad(pot)))(s)
    # absolute floor: autodiff of expm1 forms exp(-z) as expm1(-z) + 1, which loses digits once exp(-z) << 1
    np.testing.assert_allclose(pot.d1(s), d1, rtol=1e-12, atol=1e-15 * 1.7)
    np.testing.assert_allclose(pot.d2(s), d2, rtol=1e-11, atol=1e-15 * 1.7**2 / 0.05)


@pytest.mark.parametrize("family", FAMILIES)
def test_rbar_is_the_inflection_of_f_of_q_squared(family):
    for fp0, finf in [(1.0, 0.05), (3e9, 2.0), (1e-3, 1e4)]:
        pot = family(fp0=fp0, finf=finf)
        s = pot.rbar**2
        # f'(rbar^2) + 2 rbar^2 f''(rbar^2) = 0, relative to f'(rbar^2)
        assert abs(float((pot.d1(s) + 2 * s * pot.d2(s)) / pot.d1(s))) < 1e-13
        q2 = jax.grad(jax.grad(lambda q: pot(q * q)))  # noqa: B023 (called within this iteration)
        assert float(q2(0.99 * pot.rbar)) > 0 > float(q2(1.01 * pot.rbar))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_no_overflow_for_huge_arguments(family, dtype):
    pot = family(fp0=jnp.asarray(5.0, dtype), finf=jnp.asarray(1e-3, dtype))
    s = jnp.asarray([0.0, 1e-30, 1.0, 1e10, 1e20, 1e30, jnp.finfo(dtype).max], dtype)
    for g in (pot, pot.d1, pot.d2, jax.vmap(jax.grad(pot)), jax.vmap(jax.grad(pot.d1))):
        assert jnp.all(jnp.isfinite(g(s)))
    assert float(pot(s[-1])) == pytest.approx(1e-3, rel=1e-6)
    assert float(pot.d1(s[-1])) == 0.0 or float(pot.d1(s[-1])) < 1e-30


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_parameters(family, bad):
    with pytest.raises(ValueError, match="fp0"):
        family(fp0=bad, finf=1.0)
    with pytest.raises(ValueError, match="finf"):
        family(fp0=1.0, finf=bad)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("width", [256, 512])
def test_arctan_potential_is_right_at_both_cpu_vector_widths(dtype, width):
    """peridax's entry points compile for 512-bit CPU vectors, where XLA's own atan is wrong: f must not use it."""
    pot = pdx.Arctan(fp0=1.3, finf=0.04)
    s = jnp.asarray(np.concatenate([[0.0], np.logspace(-9, 9, 2000)]), dtype)
    options = {"xla_cpu_prefer_vector_width": width} if jax.default_backend() == "cpu" else {}
    f = jax.jit(lambda p, s: p(s), compiler_options=options)(pot, s)
    x = np.pi * 1.3 * np.asarray(s, np.float64) / (2 * 0.04)
    exact = 2 * 0.04 / np.pi * np.arctan(x)
    eps = np.finfo(dtype).eps
    np.testing.assert_allclose(np.asarray(f, np.float64), exact, rtol=8 * eps, atol=0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("width", [256, 512])
def test_polynomial_exp_is_within_one_ulp_at_both_cpu_vector_widths(dtype, width):
    """The force's exp(-z) (range reduction + polynomial, no division) against np.exp in float64, rounded."""
    from peridax.model._exp import Z_MAX, exp_neg

    z_max = Z_MAX[np.dtype(dtype).name]
    z = np.concatenate([[0.0], np.geomspace(1e-30, z_max, 200001), np.linspace(0.0, 50.0, 100001)]).astype(dtype)
    options = {"xla_cpu_prefer_vector_width": width} if jax.default_backend() == "cpu" else {}
    y = np.asarray(jax.jit(exp_neg, compiler_options=options)(z), np.float64)
    exact = np.exp(-z.astype(np.float64))
    normal = exact >= np.finfo(dtype).tiny
    ulps = np.abs(y[normal] - exact[normal]) / np.spacing(exact[normal].astype(dtype)).astype(np.float64)
    assert ulps.max() <= 1.5  # a correctly rounded result is within 0.5 ulp; round-off of the evaluation adds at most 1
    beyond = jnp.asarray([z_max * 1.001, 1e30, np.inf, np.nan], dtype)
    out = np.asarray(jax.jit(exp_neg, compiler_options=options)(beyond))
    assert (out[:3] == 0.0).all() and np.isnan(out[3])
    grad = jax.grad(lambda z: jnp.sum(exp_neg(z)))(jnp.asarray(z[:1000]))
    np.testing.assert_array_equal(np.asarray(grad), -np.asarray(exp_neg(jnp.asarray(z[:1000]))))
