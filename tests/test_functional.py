"""The pure functions pdx.force / pdx.energy and the methods under jax's transformations."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx

N = 16


def model_of(fp0=1.0, boundary="periodic", notch=None):
    mat = pdx.Material(potential=pdx.Exponential(fp0=fp0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / N, density=1.0)
    return pdx.Model(mat, pdx.Grid((N, N), 1.0 / N, boundary=boundary), notch=notch)


@pytest.fixture(scope="module")
def u():
    return 0.02 * jax.random.normal(jax.random.key(3), (N, N))


def test_pure_functions_equal_the_methods(u):
    """The same arithmetic, fused differently by XLA (model as argument, as constant, op by op): equal to round-off."""
    model = model_of()
    np.testing.assert_allclose(pdx.force(model, u), model.force(u), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(pdx.energy(model, u), model.energy(u), rtol=1e-13)
    np.testing.assert_allclose(pdx.force(model, u), jax.jit(model.force)(u), rtol=1e-12, atol=1e-13)


def test_force_under_the_users_jit_takes_the_model_as_an_argument(u):
    model = model_of(notch=[[-0.1, 0.5], [0.4, 0.5]])
    jitted = jax.jit(lambda m, v: pdx.force(m, v))
    assert np.allclose(jitted(model, u), model.force(u), rtol=1e-12, atol=1e-14)
    other = model_of(fp0=2.0, notch=[[-0.1, 0.5], [0.4, 0.5]])  # same structure: no retrace, other values
    assert np.allclose(jitted(other, u), other.force(u), rtol=1e-12, atol=1e-14)


def test_jit_of_a_bound_method_works(u):
    model = model_of()
    assert np.allclose(jax.jit(model.force)(u), model.force(u), rtol=1e-12, atol=1e-14)
    assert np.allclose(jax.jit(model.energy)(u), model.energy(u), rtol=1e-12)


def test_force_is_minus_the_gradient_of_the_energy(u):
    model = model_of(boundary="dirichlet")
    grad = jax.grad(pdx.energy, argnums=1)(model, u)
    np.testing.assert_allclose(-grad / model.grid.cell_area, pdx.force(model, u), rtol=1e-10, atol=1e-12)


def test_vmap_over_stacked_models(u):
    models = [model_of(fp0=f) for f in (0.5, 1.0, 2.0)]
    stacked = pdx.batch.stack_models(models)
    forces = jax.vmap(pdx.force, in_axes=(0, None))(stacked, u)
    energies = jax.vmap(pdx.energy, in_axes=(0, None))(stacked, u)
    one = jax.jit(lambda m, u: (m.force(u), m.energy(u)))  # one compiled reference for the three members
    for i, m in enumerate(models):
        force, energy = one(m, u)
        np.testing.assert_allclose(forces[i], force, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(energies[i], energy, rtol=1e-12)


def test_jvp_of_the_energy_is_the_force_along_the_tangent(u):
    model = model_of()
    tangent = jnp.sin(jnp.arange(N * N).reshape(N, N))
    _, directional = jax.jvp(lambda v: pdx.energy(model, v), (u,), (tangent,))
    expected = -model.grid.cell_area * jnp.sum(pdx.force(model, u) * tangent)
    np.testing.assert_allclose(directional, expected, rtol=1e-10)
