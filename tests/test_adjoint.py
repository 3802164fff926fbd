"""Derivatives through a run by peridax's own rules (peridax.integrate._adjoint, _reversible, _fused) against JAX's.

``adjoint="symmetric"`` rests on an identity, ``(dF/du)^T = dF/du``, and ``"reversible"`` and ``"fused"``
on the packed pass ``F + i J lam``, so their cotangents and tangents must equal JAX's own to round-off,
for every boundary, mask, notch, potential, influence, quadrature and parameter path. Three models carry
all of these; their horizons (m = eps / h = 2 and 1.5) give stencils with bonds of several lengths and
partial-area cells at a fraction of the compile time of larger m. Each test compiles one reference
(JAX's rules) and checks every rule that shares its program against it.
"""

import functools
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
NOTCH = [[0.0, 4 * H], [0.45, 4 * H]]  # between node rows 3 and 4, its tip short of the hole

MODELS = {
    "dirichlet+hole+notch": lambda: pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=2 * H),
        pdx.Grid((N, N), H, "dirichlet", mask=HOLE),
        notch=NOTCH,
    ),
    "periodic, rational, compatible": lambda: pdx.Model(
        pdx.Material(pdx.Rational(1.0, 0.05), pdx.Linear(), horizon=2 * H),
        pdx.Grid((N, N), H, "periodic"),
        quadrature="partial_area_compatible",
    ),
    "free+hole, arctan, constant": lambda: pdx.Model(
        pdx.Material(pdx.Arctan(1.0, 0.05), pdx.Constant(), horizon=1.5 * H), pdx.Grid((N, N), H, "free", mask=HOLE)
    ),
}
PATHS = {  # the fused pass alone (the density is not read: zero cotangent), and mixed with the weights' path
    "potential and density": lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density),
    "horizon, areas and fp0": lambda m: (m.material.horizon, m.area, m.material.potential.fp0),
}


@functools.cache
def _model(name):
    return MODELS[name]()


def _assert_close(ours, theirs, rtol, atol):
    """Leaf by leaf: ``|ours - theirs| <= atol * max |theirs| + rtol |theirs|`` (``atol`` relative to the leaf's size)."""
    for a, b in zip(jax.tree.leaves(theirs), jax.tree.leaves(ours), strict=True):
        np.testing.assert_allclose(b, a, rtol=rtol, atol=atol * float(jnp.max(jnp.abs(a)) + 1e-300))


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.slow
def test_force_rules_equal_jax_to_round_off(name):
    """One compiled program per model, every identity to round-off (1e-13 of each cotangent's size):

    the symmetric rule's VJP against JAX's reverse mode on both parameter paths; the packed pass
    ``F + i J lam`` against ``F`` and JAX's JVP; ``sum lam dF/dtheta`` from ``lam . F`` and ``u . J lam``
    against JAX's VJP of the potential's parameters.
    """
    model = _model(name)
    rng = np.random.default_rng(0)
    u = jnp.asarray(rng.normal(size=model.grid.shape) * 0.2)  # well past critical stretch: both branches
    lam = jnp.asarray(rng.normal(size=model.grid.shape))
    potential = lambda m: (m.material.potential.fp0, m.material.potential.finf)  # noqa: E731

    @jax.jit
    def pairs(model, u, lam):
        def one(path, force, lam):
            return jax.vjp(lambda p, u: force(eqx.tree_at(path, model, tuple(p)), u), path(model), u)[1](lam)

        ours, theirs = (lambda m, u: symmetric_force((m, u))), (lambda m, u: m.force(u))
        symmetric = [(one(path, ours, lam), one(path, theirs, lam)) for path in PATHS.values()]
        lam_d = jnp.where(jnp.asarray(model.grid.mask), lam, 0.0)  # the packed pass's cotangents: lam zero off D
        force, product = _fused.force_and_product(model, u, lam_d)
        packed = (force, product, _fused.potential_cotangents(model, u, lam_d, force, product))
        return symmetric + [(packed, (*jax.jvp(model.force, (u,), (lam_d,)), one(potential, theirs, lam_d)[0]))]

    for ours, theirs in pairs(model, u, lam):
        _assert_close(ours, theirs, rtol=0, atol=1e-13)


def _loss(adjoint, params, fixed, model, steps=24, save_every=8):
    """A loss reading every kind of output of a run; ``params | fixed``: fp0, finf, density, horizon, area, dt, u0, v0, body."""
    p = {**fixed, **params}
    where = lambda m: (m.material.potential.fp0, m.material.potential.finf, m.material.density, m.material.horizon, m.area)  # noqa: E731
    mo = eqx.tree_at(where, model, tuple(jnp.asarray(p[k]) for k in ("fp0", "finf", "density", "horizon", "area")))
    sol = pdx.simulate(
        mo, p["u0"], p["v0"], dt=p["dt"], steps=steps, save_every=save_every, adjoint=adjoint, body_force=p.get("body")
    )
    return jnp.sum(sol.u[-1] ** 3) + sol.potential[-1] + jnp.sum(sol.v[1] ** 2) + sol.kinetic[2]


def _inputs(model, amplitude, ky, *, body):
    """``(params, fixed)``: the potential, density and dt (and u0, v0, a constant body force if ``body``) to differentiate."""
    x = model.grid.coordinates()
    u0 = amplitude * jnp.sin(2 * math.pi * x[..., 0]) * jnp.sin(ky * math.pi * x[..., 1])
    params = dict(fp0=1.0, finf=0.05, density=1.0, dt=0.01)
    fixed = dict(horizon=model.material.horizon, area=model.area)
    fields = dict(u0=u0, v0=0.2 * u0, body=0.05 * jnp.sin(2 * math.pi * x[..., 1]) * jnp.asarray(model.grid.mask))
    if body:
        return {**params, **fields}, fixed
    return params, {**fixed, "u0": u0, "v0": jnp.zeros_like(u0)}


_grad = jax.jit(jax.grad(_loss, argnums=1), static_argnums=(0, 4, 5))


@pytest.mark.parametrize("name", ["dirichlet+hole+notch", "free+hole, arctan, constant"])
@pytest.mark.slow
def test_reverse_mode_rules_equal_autodiff_on_every_input(name):
    """One autodiff gradient (potential, density, dt, u0, v0, a constant body force; float64) against both reverse-mode rules.

    The adjoints as objects here (``AutodiffAdjoint()``, ...); the other tests pass their former strings.

    ``"symmetric"`` to 1e-11 (only the force's VJP differs: round-off); ``"reversible"`` to 1e-10, not
    bit for bit: the sweep back rounds ``p_n`` and ``u_n`` again, a drift that grows over one chunk
    of 8 steps only (the tolerance leaves room for longer chunks and other compilers). On the
    dirichlet model the symmetric rule runs under ``vmap`` over two members of a sweep (fp0 = 1, 1.2):
    the first is the reference's run, the second its own.
    """
    model = _model(name)
    params, fixed = _inputs(model, 0.3, 1, body=True)  # past critical stretch in places
    exact = _grad(pdx.integrate.AutodiffAdjoint(), params, fixed, model)
    _assert_close(_grad(pdx.integrate.ReversibleAdjoint(), params, fixed, model), exact, rtol=1e-10, atol=1e-12)
    symmetric = pdx.integrate.SymmetricAdjoint()
    if model.grid.boundary != "dirichlet":
        _assert_close(_grad(symmetric, params, fixed, model), exact, rtol=1e-11, atol=1e-13)
        return
    members = jnp.array([1.0, 1.2])
    swept = jax.jit(jax.vmap(lambda f: _grad(symmetric, {**params, "fp0": f}, fixed, model)))(members)
    _assert_close(jax.tree.map(lambda g: g[0], swept), exact, rtol=1e-11, atol=1e-13)  # vmap over members of a sweep
    assert abs(float(swept["fp0"][1] / swept["fp0"][0]) - 1.0) > 1e-3  # the second member is its own run


@pytest.mark.slow
def test_reversible_gradient_through_the_weights_a_sweep_and_float32():
    """``"reversible"`` on the periodic compatible model over 200 steps in chunks of 100, against float64 autodiff.

    The weights' path (horizon, areas: JAX's VJP per step back) with the potential, density and dt,
    under ``vmap`` over two members (horizons eps, 1.3 eps): the first equals autodiff to 1e-10, the
    second is its own run. In float32, the potential's, density's and dt's within 1e-4 of their norm.
    Two sources of error: the sweep back re-rounds the state each step, and ``lam . Q = (u . J lam -
    lam . F) / 2`` cancels where strains are small (``Q`` is ``z`` times smaller than ``F``, ``z = fp0 s / finf``).
    """
    model = _model("periodic, rational, compatible")
    params, fixed = _inputs(model, 0.05, 2, body=False)
    weights = {k: fixed.pop(k) for k in ("horizon", "area")}
    exact = _grad("autodiff", {**params, **weights}, fixed, model, 200, 100)
    members = jnp.array([1.0, 1.3]) * weights["horizon"]
    sweep = jax.vmap(lambda h: _grad("reversible", {**params, **weights, "horizon": h}, fixed, model, 200, 100))
    swept = jax.jit(sweep)(members)
    _assert_close(jax.tree.map(lambda g: g[0], swept), exact, rtol=1e-10, atol=1e-12)
    assert abs(float(swept["horizon"][1] / swept["horizon"][0]) - 1.0) > 1e-3  # the second member is its own run
    single32 = jax.tree.map(jnp.float32, (params, fixed))  # the weights stay the model's (float64, not differentiated)
    single = _grad("reversible", single32[0], {**single32[1], **weights}, model, 200, 100)
    ours, theirs = (np.array([d[k] for k in params]) for d in (single, exact))
    assert np.max(np.abs(ours - theirs)) <= 1e-4 * np.linalg.norm(theirs)


def test_adjoint_is_checked_and_forward_mode_needs_autodiff_or_fused():
    """An unknown adjoint names the objects and their strings; forward mode through a reverse-mode rule names what serves it."""
    model = _model("periodic, rational, compatible")
    u0 = jnp.zeros(model.grid.shape)
    params, fixed = _inputs(model, 0.05, 2, body=False)
    for wrong in ("backsolve", pdx.integrate.AutodiffAdjoint):  # a string no adjoint has; the class, not an object
        with pytest.raises(ValueError, match=r"simulate: adjoint must be one of .*SymmetricAdjoint\(\) \('symmetric'\)"):
            pdx.simulate(model, u0, u0, dt=0.01, steps=2, adjoint=wrong)
    for adjoint in ("SymmetricAdjoint", "ReversibleAdjoint"):  # jax.custom_vjp has no forward mode
        match = (
            rf"simulate\(adjoint={adjoint}\(\)\) serves reverse mode only.*custom_vjp.*AutodiffAdjoint\(\) or FusedAdjoint\(\)"
        )
        rule = getattr(pdx.integrate, adjoint)()
        with pytest.raises(TypeError, match=match):
            jax.jvp(lambda f, a=rule: _loss(a, {**params, "fp0": f}, fixed, model, 2, 1), (1.0,), (1.0,))


FEATURES = {  # a run feature as the refusal names it, and the options that give it
    "irreversible=True": dict(irreversible=True),
    "a boundary_displacement": dict(boundary_displacement=lambda t, x: 0.0 * x[..., 0]),
    "a time-dependent body_force": dict(body_force=lambda t, x: 0.0 * x[..., 0]),
}
REFUSED = {  # adjoint -> {feature its rule does not cover: what the refusal offers instead}
    "SymmetricAdjoint": {"irreversible=True": "AutodiffAdjoint", "a boundary_displacement": "AutodiffAdjoint"},
    "FusedAdjoint": {"irreversible=True": "AutodiffAdjoint", "a boundary_displacement": "AutodiffAdjoint"},
    "ReversibleAdjoint": {
        "irreversible=True": "AutodiffAdjoint",
        "a boundary_displacement": "AutodiffAdjoint",
        "a time-dependent body_force": "SymmetricAdjoint",
    },
}
ENTRY_POINTS = {  # path name -> a run of `model` on it with `options` (the refusal comes before any work)
    "simulate": lambda model, u0, **options: pdx.simulate(model, u0, u0, dt=0.01, steps=2, **options),
    "simulate_chunks": lambda model, u0, **options: next(
        pdx.integrate.simulate_chunks(model, u0, u0, dt=0.01, chunks=1, steps_per_chunk=2, **options)
    ),
    "sweep": lambda model, u0, **options: pdx.batch.sweep([model], u0, u0, dt=0.01, steps=2, **options),
}


@pytest.mark.parametrize("adjoint", REFUSED)
def test_adjoints_refuse_the_runs_their_rules_do_not_cover(adjoint):
    """Each adjoint (by its former string) on each entry point, for each feature its rule does not cover.

    The refusal names the entry point, the adjoint, the feature and what to use instead; before
    this, ``"symmetric"`` and ``"fused"`` ran such runs by JAX's own rules (autodiff) without a word.
    """
    model = _model("dirichlet+hole+notch")
    u0 = jnp.zeros(model.grid.shape)
    name = {"SymmetricAdjoint": "symmetric", "FusedAdjoint": "fused", "ReversibleAdjoint": "reversible"}[adjoint]
    for path, run in ENTRY_POINTS.items():
        for feature, instead in REFUSED[adjoint].items():
            match = rf"{path}\(adjoint={adjoint}\(\)\) cannot serve a run with {feature}: .*; use adjoint={instead}\(\)"
            with pytest.raises(ValueError, match=match):
                run(model, u0, adjoint=name, **FEATURES[feature])


# -- adjoint="fused": forward mode, two tangents per packed pass (peridax.integrate._fused) --


@pytest.mark.slow
def test_fused_forward_mode_equals_autodiff_and_refuses_reverse_mode():
    """``jacfwd`` over 4 parameters (a tangent beside ``F``, a pair, a single) and under ``vmap`` of members.

    The members' JVP along ``(1, 1, 1, 1)`` is compared with autodiff's Jacobian times that direction.
    """
    model = _model("dirichlet+hole+notch")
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
    exact = jac("autodiff", theta)
    np.testing.assert_allclose(jac(pdx.integrate.FusedAdjoint(), theta), exact, rtol=1e-11, atol=1e-13)
    members = jnp.stack([theta, theta * jnp.array([1.2, 1.0, 1.0, 1.0])])
    swept = jax.jit(jax.vmap(lambda t: jax.jvp(lambda t: loss("fused", t), (t,), (jnp.ones(4),))[1]))(members)
    np.testing.assert_allclose(swept[0], exact @ jnp.ones(4), rtol=1e-11)
    for transform in (jax.grad, lambda f: lambda t: jax.vjp(f, t)):  # reverse mode: the refusal, not JAX's raw error
        with pytest.raises(ValueError, match=r"simulate\(adjoint=FusedAdjoint\(\)\) serves forward mode only.*SymmetricAdjoint"):
            transform(lambda t: loss("fused", t)[0])(theta)


def test_fused_refuses_reverse_mode_on_every_entry_point():
    """``jax.grad`` through ``adjoint="fused"`` on ``simulate_chunks`` and ``sweep`` (``simulate``: above) names the
    entry point and the reverse-mode adjoints; refused while the reverse pass is traced, before any compile."""
    model = _model("periodic, rational, compatible")
    x = model.grid.coordinates()
    u0 = 0.05 * jnp.sin(2 * math.pi * x[..., 0])
    for path, run in ENTRY_POINTS.items():
        if path == "simulate":
            continue
        loss = lambda fp0, run=run: jnp.sum(  # noqa: E731
            jnp.asarray(run(eqx.tree_at(lambda m: m.material.potential.fp0, model, fp0), u0, adjoint="fused").u) ** 2
        )
        match = rf"{path}\(adjoint=FusedAdjoint\(\)\) serves forward mode only.*SymmetricAdjoint\(\) or ReversibleAdjoint\(\)"
        with pytest.raises(ValueError, match=match):
            jax.grad(loss)(1.0)
