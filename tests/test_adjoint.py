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
from peridax.integrate import _fused
from peridax.integrate._adjoint import symmetric_force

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
    grads = {a: jax.grad(_final, argnums=(1, 2, 3))(a, 1.0, 0.05, u0, model) for a in ("autodiff", "symmetric")}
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
    with pytest.raises(TypeError, match="custom_vjp"):
        jax.jvp(lambda f: _loss("reversible", (f, 0.05, 1.0, 0.01), u0, u0, None, model, 2, 1), (1.0,), (1.0,))


# -- adjoint="reversible": Verlet stepped back, one packed pass per step back (peridax.integrate._reversible) --


@pytest.mark.parametrize("name", MODELS)
def test_packed_pass_equals_force_its_jvp_and_parameter_cotangents(name):
    """``F + i J lam`` in one pass, and ``sum lam dF/dtheta`` from ``lam . F`` and ``u . J lam``: identities, to round-off."""
    model = MODELS[name]()
    rng = np.random.default_rng(1)
    u = jnp.asarray(rng.normal(size=model.grid.shape) * 0.2)  # both branches of the potential
    lam = jnp.where(jnp.asarray(model.grid.mask), jnp.asarray(rng.normal(size=model.grid.shape)), 0.0)
    path = lambda m: (m.material.potential.fp0, m.material.potential.finf)  # noqa: E731

    @jax.jit
    def both(model, u, lam):
        force, product = _fused.force_and_product(model, u, lam)
        theirs = jax.jvp(model.force, (u,), (lam,))
        pulled = jax.vjp(lambda p: eqx.tree_at(path, model, p).force(u), path(model))[1](lam)[0]
        return (force, product, _fused.potential_cotangents(model, u, lam, force, product)), (*theirs, pulled)

    ours, theirs = both(model, u, lam)
    for a, b in zip(jax.tree.leaves(theirs), jax.tree.leaves(ours)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(a))))


def _loss(adjoint, theta, u0, v0, body, model, steps=24, save_every=8):
    fp0, finf, density, dt = (jnp.asarray(t) for t in theta)
    mo = eqx.tree_at(
        lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density), model, (fp0, finf, density)
    )
    sol = pdx.simulate(mo, u0, v0, dt=dt, steps=steps, save_every=save_every, adjoint=adjoint, body_force=body)
    return jnp.sum(sol.u[-1] ** 3) + sol.potential[-1] + jnp.sum(sol.v[1] ** 2) + sol.kinetic[2]


@pytest.mark.parametrize("name", ["dirichlet+hole", "free+hole, arctan"])
def test_reversible_gradient_equals_autodiff(name):
    """Every input at once (potential, density, dt, u0, v0, a constant body force), float64: equal to 1e-10.

    Not bit for bit: the sweep back rounds ``p_n`` and ``u_n`` again; over chunks of 8 steps that
    stays near 1e-15 relative here (the tolerance leaves room for longer chunks and other compilers).
    """
    model = MODELS[name]()
    x = model.grid.coordinates()
    u0 = 0.3 * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(math.pi * x[..., 1])  # past critical stretch in places
    body = 0.05 * jnp.sin(2 * math.pi * x[..., 1]) * jnp.asarray(model.grid.mask)
    theta = (1.0, 0.05, 1.0, 0.01)
    grad = jax.jit(jax.grad(_loss, argnums=(1, 2, 3, 4)), static_argnums=0)
    ours, theirs = grad("reversible", theta, u0, 0.2 * u0, body, model), grad("autodiff", theta, u0, 0.2 * u0, body, model)
    for a, b in zip(jax.tree.leaves(theirs), jax.tree.leaves(ours)):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12 * float(jnp.max(jnp.abs(a))))


def test_reversible_gradient_through_the_weights_and_a_sweep():
    """The weights' path (horizon, areas: JAX's VJP per step back) and ``vmap`` over members."""
    model = MODELS["periodic"]()
    x = model.grid.coordinates()
    u0 = 0.05 * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(2 * math.pi * x[..., 1])

    def loss(adjoint, horizon, area):
        mo = eqx.tree_at(lambda m: (m.material.horizon, m.area), model, (horizon, area))
        return jnp.sum(pdx.simulate(mo, u0, jnp.zeros_like(u0), dt=0.01, steps=12, save_every=6, adjoint=adjoint).u[-1] ** 2)

    grad = jax.jit(jax.grad(loss, argnums=(1, 2)), static_argnums=0)
    args = (model.material.horizon, model.area)
    for a, b in zip(jax.tree.leaves(grad("autodiff", *args)), jax.tree.leaves(grad("reversible", *args))):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12 * float(jnp.max(jnp.abs(a))))
    members = jnp.array([1.0, 1.3]) * model.material.horizon
    swept = jax.jit(jax.vmap(jax.grad(lambda h: loss("reversible", h, model.area))))(members)
    np.testing.assert_allclose(swept[0], grad("autodiff", *args)[0], rtol=1e-10)
    assert abs(float(swept[1] / swept[0]) - 1.0) > 1e-3  # the second member is its own run


def test_reversible_gradient_in_float32_is_within_its_round_off():
    """float32 against float64 autodiff: within 1e-4 of the gradient's norm (measured ~1e-6 here).

    Two sources: the sweep back re-rounds the state each step, and ``lam . Q = (u . J lam - lam . F) / 2``
    cancels where strains are small (``Q`` is ``z`` times smaller than ``F``, ``z = fp0 s / finf``).
    """
    model = MODELS["periodic"]()
    x = model.grid.coordinates()
    u0 = 0.05 * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(2 * math.pi * x[..., 1])
    theta = (1.0, 0.05, 1.0, 0.01)
    grad = jax.jit(
        jax.grad(lambda adjoint, t, u: _loss(adjoint, t, u, 0 * u, None, model, 200, 100), argnums=1), static_argnums=0
    )
    exact = np.asarray(grad("autodiff", theta, u0))
    single = np.asarray(grad("reversible", jax.tree.map(lambda t: jnp.float32(t), theta), u0.astype(jnp.float32)))
    assert np.max(np.abs(single - exact)) <= 1e-4 * np.linalg.norm(exact)


def test_reversible_is_refused_where_the_run_cannot_be_stepped_back():
    model = MODELS["dirichlet+hole"]()
    u0 = jnp.zeros(model.grid.shape)
    refused = {
        "irreversible": dict(irreversible=True),
        "boundary_displacement": dict(boundary_displacement=lambda t, x: 0.0 * x[..., 0]),
        "body_force": dict(body_force=lambda t, x: 0.0 * x[..., 0]),
    }
    for what, options in refused.items():
        with pytest.raises(ValueError, match=f"adjoint='reversible'.*{what}"):
            pdx.simulate(model, u0, u0, dt=0.01, steps=2, adjoint="reversible", **options)


# -- adjoint="fused": forward mode, two tangents per packed pass (peridax.integrate._fused) --


def test_fused_forward_mode_equals_autodiff_and_refuses_reverse_mode():
    """``jacfwd`` over 4 parameters (a tangent beside ``F``, a pair, a single) and under ``vmap`` of members."""
    model = MODELS["notch"]()
    x = model.grid.coordinates()
    u0 = 0.3 * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(math.pi * x[..., 1])

    def loss(adjoint, theta):
        fp0, finf, density, horizon = theta
        mo = eqx.tree_at(
            lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density, m.material.horizon),
            model,
            (fp0, finf, density, horizon),
        )
        sol = pdx.simulate(mo, u0, jnp.zeros_like(u0), dt=0.01, steps=12, save_every=6, adjoint=adjoint)
        return jnp.stack([jnp.sum(sol.u[-1] ** 3), sol.potential[-1]])

    theta = jnp.array([1.0, 0.05, 1.0, float(model.material.horizon)])
    jac = jax.jit(jax.jacfwd(loss, argnums=1), static_argnums=0)
    np.testing.assert_allclose(jac("fused", theta), jac("autodiff", theta), rtol=1e-11, atol=1e-13)
    members = jnp.stack([theta, theta * jnp.array([1.2, 1.0, 1.0, 1.0])])
    swept = jax.jit(jax.vmap(lambda t: jax.jvp(lambda t: loss("fused", t), (t,), (jnp.ones(4),))[1]))(members)
    np.testing.assert_allclose(swept[0], jax.jvp(lambda t: loss("autodiff", t), (theta,), (jnp.ones(4),))[1], rtol=1e-11)
    with pytest.raises(ValueError, match="Linearization"):  # its rule is not transposable: reverse mode raises
        jax.grad(lambda t: loss("fused", t)[0])(theta)
