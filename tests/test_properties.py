"""Property-based tests (hypothesis) of the model's invariants, over random potentials, influence
functions, horizons, boundaries and fields.

Shapes are fixed (a 12 x 12 grid, a stencil of reach 2 shared by every horizon in [h, 1.45 h]). The grid
spacing is static and differs per example, so each example compiles what it evaluates: once, as one
program (the energies of several fields as one ``vmap``, the force with the energy's derivative). Example counts are bounded by the "peridax" settings profile (``HYPOTHESIS_PROFILE=thorough``
for a longer search).
"""

import math
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import peridax as pdx

settings.register_profile(
    "peridax", max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("thorough", max_examples=200, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "peridax"))

N, RADIUS = 12, 2
FAMILIES = (pdx.Exponential, pdx.Arctan, pdx.Rational)
HOLE = np.ones((N, N), bool)
HOLE[4:8, 4:8] = False  # centred: the grid keeps its square symmetry
BOUNDARIES = {"periodic": {}, "dirichlet": {}, "free with a hole": {"mask": HOLE}}


def curvature_bound(pot) -> float:
    """``sup_s |f''(s)|`` in closed form (Exponential and Rational at s = 0; Arctan at x = 1/sqrt(3))."""
    k = float(pot.fp0) ** 2 / float(pot.finf)
    return {pdx.Exponential: k, pdx.Rational: 2.0 * k, pdx.Arctan: math.pi * k * 9.0 / (16.0 * math.sqrt(3.0))}[type(pot)]


@st.composite
def models(draw, boundaries=tuple(BOUNDARIES)):
    boundary = draw(st.sampled_from(boundaries))
    h = 10.0 ** draw(st.floats(-4, 3)) / N  # bodies from 0.1 mm to 1 km
    grid = pdx.Grid((N, N), h, boundary=boundary.split()[0], **BOUNDARIES[boundary])
    family = draw(st.sampled_from(FAMILIES))
    fp0, finf = 10.0 ** draw(st.floats(-3, 12)), 10.0 ** draw(st.floats(-3, 6))
    c0 = draw(st.floats(0.1, 2.0))
    coeffs = [c0, draw(st.floats(-c0, 1.0)), draw(st.floats(0.0, 1.0))]  # >= c0 (1 - q) >= 0 on [0, 1]
    m = draw(st.floats(1.0, 1.45))
    material = pdx.Material(
        potential=family(fp0=fp0, finf=finf), influence=pdx.Polynomial(coeffs), horizon=m * h, density=draw(st.floats(0.1, 10.0))
    )
    return pdx.Model(material, grid, stencil_radius=RADIUS)


@st.composite
def fields(draw, model):
    """A random field and collar with bond stretches up to ``amplitude`` times critical (log-uniform 1e-3 .. 1e3)."""
    seed, amplitude = draw(st.integers(0, 2**31 - 1)), 10.0 ** draw(st.floats(-3, 3))
    ku, kg = jax.random.split(jax.random.PRNGKey(seed))
    scale = amplitude * float(model.material.critical_stretch(model.grid.spacing))
    return scale * jax.random.normal(ku, model.grid.shape), scale * jax.random.normal(kg, model.padded_shape)


def evaluate(model, u, g):
    """Energy and the energy of transformed fields (one ``vmap`` of the energy over the six fields: one compile)."""
    fields = dict(
        energy=(u, g),
        negated=(-u, -g),
        shifted=(u + 0.37 * jnp.max(jnp.abs(u)), g),
        rotated=(jnp.rot90(u), jnp.rot90(g)),
        flipped=(u[::-1], g[::-1]),
        transposed=(u.T, g.T),
    )
    us, gs = (jnp.stack([f[i] for f in fields.values()]) for i in (0, 1))
    energies = np.asarray(jax.vmap(model.energy)(us, gs))
    return {name: float(e) for name, e in zip(fields, energies)}


@eqx.filter_jit
def _force_and_derivative(model, u, g, du):
    """``F(u)`` and ``d/dt PD_h(u + t du)`` at ``t = 0`` (forward mode), as one program."""
    return model.force(u, g), jax.jvp(lambda u: model.energy(u, g), (u,), (du,))[1]


@given(data=st.data())
@pytest.mark.slow
def test_force_is_minus_the_gradient_of_the_energy(data):
    """``d/dt PD_h(u + t du) = -h^2 F(u) . du`` for a random direction ``du`` (forward mode: one pass)."""
    model = data.draw(models())
    u, g = data.draw(fields(model))
    du = jax.random.normal(jax.random.PRNGKey(data.draw(st.integers(0, 2**31 - 1))), u.shape)
    force, derivative = _force_and_derivative(model, u, g, du)
    work = model.grid.cell_area * jnp.sum(force * du)
    scale = model.grid.cell_area * float(jnp.sqrt(jnp.sum(force**2) * jnp.sum(du**2)))
    assert abs(float(derivative) + float(work)) <= 1e-11 * scale + 1e-300


@given(data=st.data())
def test_energy_is_non_negative_even_under_u_to_minus_u_and_symmetric(data):
    model = data.draw(models())
    u, g = data.draw(fields(model))
    out = evaluate(model, u, g)
    e = out["energy"]
    assert e >= 0
    for name in ("negated", "rotated", "flipped", "transposed"):  # the same bond energies, summed in another order
        assert abs(out[name] - e) <= 1e-12 * e, name
    if model.grid.boundary == "periodic":
        assert abs(out["shifted"] - e) <= 1e-9 * e


@given(data=st.data())
def test_force_below_critical_is_linear_up_to_the_curvature_bound(data):
    """``|F - F_lin|_i <= 4 sum_o w_o kappa s_io |eta_io| / r_o`` with ``kappa = sup |f''|`` (mean value theorem)."""
    model = data.draw(models(boundaries=("periodic",)))
    seed = data.draw(st.integers(0, 2**31 - 1))
    fraction = 10.0 ** data.draw(st.floats(-4, 0))  # of the critical stretch of the shortest bond
    u = (
        fraction
        * float(model.material.critical_stretch(model.grid.spacing))
        / 2.0
        * np.asarray(jax.random.uniform(jax.random.PRNGKey(seed), (N, N), minval=-1, maxval=1))
    )
    force = np.asarray(model.force(jnp.asarray(u)))
    pot = model.material.potential
    linear, bound = np.zeros_like(u), np.zeros_like(u)
    for o, r, w in zip(model.offsets, model.bond_length, np.asarray(model.weights)):
        eta = np.roll(u, (-o[0], -o[1]), axis=(0, 1)) - u
        linear += 4.0 * w * float(pot.fp0) * eta / r
        bound += 4.0 * w * curvature_bound(pot) * (eta * eta / r) * np.abs(eta) / r
    assert np.all(np.abs(force - linear) <= bound * (1 + 1e-9) + 1e-12 * np.max(np.abs(linear)))


@given(model=models(), factors=st.lists(st.floats(1.0, 1e6), min_size=2, max_size=4))
def test_stable_time_step_decreases_with_stiffness(model, factors):
    """Scaling ``f'(0)`` (or ``J``) by ``lam >= 1`` multiplies the stiffness: ``dt`` drops like ``1 / sqrt(lam)``."""
    dt0 = float(model.stable_time_step())
    dts = []
    for lam in sorted(factors):
        stiffer = eqx.tree_at(lambda m: m.material.potential.fp0, model, model.material.potential.fp0 * lam)
        dts.append(float(stiffer.stable_time_step()))
        np.testing.assert_allclose(dts[-1] * math.sqrt(lam), dt0, rtol=1e-9)
    assert all(a >= b for a, b in zip(dts, dts[1:])) and dts[0] <= dt0 * (1 + 1e-12)


@given(model=models(), seed=st.integers(0, 2**31 - 1))
def test_damage_is_in_the_unit_interval(model, seed):
    u = (
        10.0
        * float(model.material.critical_stretch(model.grid.spacing))
        * jax.random.normal(jax.random.PRNGKey(seed), model.grid.shape)
    )
    collar = jnp.zeros(model.padded_shape) if model.grid.boundary == "dirichlet" else None  # a collar at rest, said so
    d = np.asarray(pdx.damage(model, u, collar=collar))
    assert np.all((d >= 0) & (d <= 1))


# -- potentials at every scale ---------------------------------------------------------------------


def exact(family, fp0, finf, s):
    """``f, f', f''`` in extended precision from the closed forms (an independent reference)."""
    fp0, finf, s = (np.asarray(a, np.longdouble) for a in (fp0, finf, s))
    z = fp0 * s / finf
    if family is pdx.Exponential:
        e = np.exp(-z)
        return finf * -np.expm1(-z), fp0 * e, -(fp0 * fp0 / finf) * e
    if family is pdx.Rational:
        w = 1 / (1 + z)
        return finf * z * w, fp0 * w * w, -2 * (fp0 * fp0 / finf) * w**3
    x = np.pi * z / 2
    inv = 1 / (1 + x * x)
    return (2 / np.pi) * finf * np.arctan(x), fp0 * inv, -(np.pi * fp0 * fp0 / finf) * x * inv * inv


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("family", FAMILIES)
def test_potentials_are_accurate_from_tiny_to_huge_arguments(family, dtype):
    """Relative error of ``f, f', f''`` within a few ulp wherever the value is a normal number of the dtype."""
    z = np.logspace(-30, 30, 121)
    ulp, tiny = np.finfo(dtype).eps, np.finfo(dtype).tiny
    for fp0, finf in ((1.6e5, 1e-3), (1.0, 1.0), (1.6e11, 1e6)):
        pot = family(fp0=np.asarray(fp0, dtype), finf=np.asarray(finf, dtype))
        s = (z * finf / fp0).astype(dtype)
        got = [np.asarray(v, np.longdouble) for v in (pot(s), pot.d1(s), pot.d2(s))]
        ref = exact(family, pot.fp0, pot.finf, s)
        scales = (finf, fp0, fp0 * fp0 / finf)  # of f, f', f'': what is below 1e-30 of it counts as zero
        for name, a, b, scale in zip(("f", "f'", "f''"), got, ref, scales):
            normal = s > tiny  # XLA flushes subnormal inputs (and intermediates) to zero
            assert np.all(np.isfinite(a))
            err = (np.abs(a - b) / (np.abs(b) + 1e-30 * scale))[normal]
            assert np.max(err) < 16 * ulp, (name, fp0, finf, float(np.max(err)), z[normal][np.argmax(err)])


@given(
    family=st.sampled_from(FAMILIES), lf=st.floats(-3, 12), lg=st.floats(-3, 6), dtype=st.sampled_from([np.float32, np.float64])
)
def test_rbar_is_the_inflection_and_exact_at_every_scale(family, lf, lg, dtype):
    pot = family(fp0=np.asarray(10.0**lf, dtype), finf=np.asarray(10.0**lg, dtype))
    rbar = np.asarray(pot.rbar, np.longdouble)
    fp0, finf = np.longdouble(pot.fp0), np.longdouble(pot.finf)
    closed = {
        pdx.Exponential: finf / (2 * fp0),
        pdx.Arctan: 2 * finf / (np.sqrt(np.longdouble(3)) * np.pi * fp0),
        pdx.Rational: finf / (3 * fp0),
    }
    assert abs(rbar / np.sqrt(closed[family]) - 1) < 4 * np.finfo(dtype).eps
    _, d1, d2 = exact(family, fp0, finf, rbar * rbar)
    assert abs(d1 + 2 * rbar * rbar * d2) < 16 * np.finfo(dtype).eps * d1  # f'(rbar^2) + 2 rbar^2 f''(rbar^2) = 0
    material = pdx.Material(potential=pot, influence=pdx.Linear(), horizon=np.asarray(1.0, dtype))
    for r in (1e-12, 1.0, 1e12):
        assert (
            abs(
                np.longdouble(material.critical_stretch(np.asarray(r, dtype)))
                / (np.sqrt(np.longdouble(np.asarray(r, dtype))) * rbar)
                - 1
            )
            < 4 * np.finfo(dtype).eps
        )


@given(family=st.sampled_from(FAMILIES), lf=st.floats(-3, 12), lg=st.floats(-3, 6), ls=st.floats(-40, 40))
def test_potentials_are_concave_bounded_and_below_their_tangent(family, lf, lg, ls):
    pot = family(fp0=10.0**lf, finf=10.0**lg)
    s = 10.0**ls
    f, d1, d2 = float(pot(s)), float(pot.d1(s)), float(pot.d2(s))
    assert 0 <= f <= float(pot.finf) * (1 + 1e-15) and f <= float(pot.fp0) * s * (1 + 1e-15)
    assert 0 <= d1 <= float(pot.fp0) and d2 <= 0
