"""``adjoint="symmetric"``: reverse mode through the force by forward-mode products (peridax.integrate._adjoint).

The rule rests on an identity, ``(dF/du)^T = dF/du``, so its cotangents must equal JAX's own
to round-off, for every boundary, mask, notch, potential and parameter path.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.integrate._adjoint import symmetric_force
from peridax.integrate._simulate import ADJOINTS

N, H = 14, 1.0 / 14
HOLE = np.ones((N, N), bool)
HOLE[5:9, 6:9] = False

MODELS = {
    "periodic": lambda: pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * H), pdx.Grid((N, N), H, "periodic")
    ),
    "dirichlet+hole": lambda: pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * H), pdx.Grid((N, N), H, "dirichlet", mask=HOLE)
    ),
    "free+hole, arctan": lambda: pdx.Model(
        pdx.Material(pdx.Arctan(1.0, 0.05), pdx.Constant(), horizon=2.5 * H), pdx.Grid((N, N), H, "free", mask=HOLE)
    ),
    "notch": lambda: pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=3 * H),
        pdx.Grid((N, N), H, "dirichlet"),
        notch=[[0.0, 0.5], [0.45, 0.5]],
    ),
    "rational, compatible": lambda: pdx.Model(
        pdx.Material(pdx.Rational(1.0, 0.05), pdx.Linear(), horizon=3 * H),
        pdx.Grid((N, N), H, "periodic"),
        quadrature="partial_area_compatible",
    ),
}
PATHS = {  # the fused pass alone (the density is not read: zero cotangent), and mixed with the weights' path
    "potential and density": lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density),
    "horizon, areas and fp0": lambda m: (m.material.horizon, m.area, m.material.potential.fp0),
}


@pytest.mark.parametrize("name", MODELS)
def test_force_cotangents_equal_jax_reverse_mode_to_round_off(name):
    model = MODELS[name]()
    rng = np.random.default_rng(0)
    u = jnp.asarray(rng.normal(size=model.grid.shape) * 0.2)  # well past critical stretch: both branches
    lam = jnp.asarray(rng.normal(size=model.grid.shape))

    @jax.jit  # one compile per model: every path, both rules
    def pulled(model, u, lam):
        def one(path, force):
            return jax.vjp(lambda p, u: force(eqx.tree_at(path, model, tuple(p)), u), path(model), u)[1](lam)

        return [(one(path, lambda m, u: m.force(u)), one(path, lambda m, u: symmetric_force((m, u)))) for path in PATHS.values()]

    for jaxs, ours in pulled(model, u, lam):
        for a, b in zip(jax.tree.leaves(jaxs), jax.tree.leaves(ours)):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(a)) + 1e-300))


def _final(adjoint, fp0, finf, u0, model):
    mo = eqx.tree_at(lambda m: (m.material.potential.fp0, m.material.potential.finf), model, (fp0, finf))
    sol = pdx.simulate(
        mo,
        u0,
        jnp.zeros_like(u0),
        dt=0.01,
        steps=20,
        save_every=5,
        adjoint=adjoint,
        body_force=lambda t, x: 0.05 * jnp.cos(2.0 * t) * jnp.sin(2 * math.pi * x[..., 1]),
    )
    return jnp.sum(sol.u[-1] ** 3) + sol.potential[-1] + jnp.sum(sol.v[2] ** 2)


def test_gradient_through_simulate_equals_autodiff_and_batches():
    model = MODELS["dirichlet+hole"]()
    x = model.grid.coordinates()
    u0 = 0.2 * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(math.pi * x[..., 1])
    grads = {a: jax.grad(_final, argnums=(1, 2, 3))(a, 1.0, 0.05, u0, model) for a in ADJOINTS}
    for a, b in zip(jax.tree.leaves(grads["autodiff"]), jax.tree.leaves(grads["symmetric"])):
        np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-13 * float(jnp.max(jnp.abs(a))))
    batched = jax.vmap(jax.grad(lambda f: _final("symmetric", f, 0.05, u0, model)))(jnp.array([1.0, 1.2]))
    np.testing.assert_allclose(batched[0], grads["autodiff"][0], rtol=1e-11)  # vmap over members of a sweep
    assert abs(float(batched[1] / batched[0]) - 1.0) > 1e-3  # the second member is its own run


def test_adjoint_is_checked_and_forward_mode_needs_autodiff():
    model = MODELS["periodic"]()
    u0 = jnp.zeros(model.grid.shape)
    with pytest.raises(ValueError, match="adjoint"):
        pdx.simulate(model, u0, u0, dt=0.01, steps=2, adjoint="backsolve")
    with pytest.raises(TypeError, match="custom_vjp"):  # jax.custom_vjp has no forward mode
        jax.jvp(lambda f: _final("symmetric", f, 0.05, u0, model), (1.0,), (1.0,))
