"""Run health in simulate: the first bad step, its time and quantity, per member under vmap."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.integrate import _simulate as _integrate
from peridax.integrate._stepper import Limits

N, STEPS = 16, 40
OFF = 1e300  # a bound that never trips: every run below shares one compiled scan with both checks on


@pytest.fixture(scope="module")
def setup():
    material = pdx.Material(
        potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=1.5 / N
    )  # m = 1.5: a small stencil compiles fast
    model = pdx.Model(material, pdx.Grid((N, N), 1.0 / N))
    x = model.grid.coordinates()
    noise = 1e-9 * jax.random.normal(jax.random.PRNGKey(0), (N, N))
    u0 = 1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) + noise
    return model, u0, float(eqx.filter_jit(lambda m: m.stable_time_step())(model))  # one compile, not op by op


def run(setup, factor, *, max_displacement=OFF, max_energy_residual=OFF, **kw):
    model, u0, dt = setup
    return pdx.simulate(
        model,
        u0,
        jnp.zeros_like(u0),
        dt=factor * dt,
        steps=STEPS,
        allow_unstable=True,
        max_displacement=max_displacement,
        max_energy_residual=max_energy_residual,
        **kw,
    )


def test_checks_do_not_change_a_healthy_run(setup):
    model, u0, dt = setup
    unchecked = Limits(None, None, enabled=False)  # no check at all: the internal switch simulate does not offer
    args = (None, None, STEPS, 1, unchecked, None, jnp.asarray(0), "autodiff", "state")
    plain = _integrate._solve_jit(model, u0, jnp.zeros_like(u0), jnp.asarray(0.9 * dt), *args)
    checked = run(setup, 0.9, max_displacement=1.0, max_energy_residual=0.5)
    assert int(checked.first_bad_step) == -1 and int(checked.bad_check) == 0 and bool(checked.healthy)
    assert int(plain.first_bad_step) == -1
    np.testing.assert_array_equal(plain.u, checked.u)
    np.testing.assert_array_equal(plain.potential, checked.potential)


def test_unstable_step_caught_by_displacement_bound_at_the_first_step_past_it(setup):
    with pytest.raises(pdx.RunError, match=r"step \d+ \(t = .* s\): max \|u\| = .* passed max_displacement"):
        run(setup, 2.0, max_displacement=0.05)
    sol = run(setup, 2.0, max_displacement=0.05, throw=False)
    peak = np.max(np.abs(sol.u), axis=(1, 2))
    expected = int(np.argmax(peak > 0.05))
    assert expected > 0 and int(sol.first_bad_step) == expected
    assert pdx.integrate.CHECKS[int(sol.bad_check)] == "max_displacement" and float(sol.bad_value) == peak[expected]


def test_unstable_step_caught_by_energy_residual_at_the_first_save_past_it(setup):
    sol = run(setup, 2.0, max_energy_residual=0.5, throw=False)
    k, p, w, lw, cw = (np.asarray(a) for a in (sol.kinetic, sol.potential, sol.work, sol.load_work, sol.collar_work))
    put_in = k[0] + p[0] + abs(w[0]) + np.maximum.accumulate(np.abs(w - w[0] - lw) + np.abs(cw))  # energy put in so far
    residual = (sol.total_energy - sol.total_energy[0] + sol.load_work - sol.collar_work) / put_in
    expected = int(np.argmax(np.abs(residual) > 0.5))
    assert expected > 0 and int(sol.first_bad_step) == expected
    assert pdx.integrate.CHECKS[int(sol.bad_check)] == "max_energy_residual"
    np.testing.assert_allclose(float(sol.bad_value), residual[expected], rtol=1e-12)


def test_non_finite_state_named_at_the_exact_step(setup):
    model, u0, dt = setup
    # a load growing like exp(300 n): u overflows a few steps in
    # (the energy alarm, off here, would stop it at step 1: the trapezoid load work cannot follow exp(300 n))
    kw = dict(
        dt=dt, steps=STEPS, body_force=lambda t, x: jnp.exp(300.0 * t / dt) * jnp.ones(x.shape[:-1]), max_energy_residual=None
    )
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), throw=False, **kw)
    finite = np.isfinite(np.asarray(sol.u)).all(axis=(1, 2)) & np.isfinite(np.asarray(sol.v)).all(axis=(1, 2))
    expected = int(np.argmin(finite))
    assert (
        0 < expected < STEPS
        and int(sol.first_bad_step) == expected
        and pdx.integrate.CHECKS[int(sol.bad_check)] == "non-finite state"
    )
    with pytest.raises(pdx.RunError, match=rf"step {expected} \(t = {expected * dt:.6g} s\): the state is not finite"):
        pdx.simulate(model, u0, jnp.zeros_like(u0), **kw)


def test_vmap_flags_only_the_bad_member(setup):
    model, u0, dt = setup
    batched = jax.vmap(lambda d: run((model, u0, 1.0), d, max_displacement=0.05, throw=False))(jnp.array([0.5, 2.0, 0.9]) * dt)
    alone = run(setup, 2.0, max_displacement=0.05, throw=False)
    np.testing.assert_array_equal(batched.first_bad_step, [-1, int(alone.first_bad_step), -1])
    np.testing.assert_array_equal(batched.healthy, [True, False, True])
    with pytest.raises(pdx.RunError, match=rf"member \(1,\): the run went bad at step {int(alone.first_bad_step)} "):
        batched.raise_if_bad()


def test_under_jit_with_throw_the_error_surfaces(setup):
    model, u0, dt = setup
    f = jax.jit(lambda d: run((model, u0, 1.0), d, max_displacement=0.05).u)
    f(0.5 * dt).block_until_ready()
    with pytest.raises(Exception, match="the run went bad \\(max_displacement\\)"):
        f(2.0 * dt).block_until_ready()


def test_large_rigid_offset_keeps_float32_precision(setup):
    """u0 = c + w with c = 1024: the scan carries u - c, so eta loses nothing to c's exponent."""
    model, u0, dt = setup
    c, w = 1024.0, 1e-3 * jnp.sin(2 * jnp.pi * model.grid.coordinates()[..., 0])
    u32 = (w + c).astype(jnp.float32)
    v0 = jnp.full((N, N), 3.0, jnp.float32)  # a rigid velocity too: c(t) = 1024 + 3 t
    sol = pdx.simulate(model, u32, v0, dt=0.9 * dt, steps=STEPS)
    ref = run((model, np.asarray(u32, np.float64) - c, dt), 0.9)
    # without the rigid split the float32 potential energy is off by > 100% here (u's rounding, 6e-5, is 6% of w)
    assert np.max(np.abs(sol.potential - ref.potential)) < 1e-5 * np.max(ref.potential)
    shift = c + 3.0 * np.asarray(ref.t)[:, None, None]
    assert np.max(np.abs(np.asarray(sol.u, np.float64) - shift - ref.u)) <= 2 * np.spacing(np.float32(c + 3 * ref.t[-1]))


def test_gradient_flows_through_the_checked_run(setup):
    """d PD(u(T)) / d(amplitude) by reverse mode equals the central difference (checks and rigid split on)."""
    model, u0, dt = setup
    final_energy = lambda a: run((model, a * u0 + 2.0, dt), 0.9, max_displacement=10.0).potential[-1]
    grad = float(jax.grad(final_energy)(1.0))
    step = 1e-4
    central = (float(final_energy(1.0 + step)) - float(final_energy(1.0 - step))) / (2 * step)
    np.testing.assert_allclose(grad, central, rtol=1e-6)


def test_nan_energy_residual_trips_max_energy_residual():
    """float32, velocities of 1e20: the kinetic energy overflows to inf and the residual is NaN (inf - inf),
    while the state stays finite; ``not |r| <= bound`` flags it at the first save (``|r| > bound`` would not)."""
    model = pdx.Model(
        pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=1.5 / 16), pdx.Grid((16, 16), 1 / 16)
    )  # 8 offsets: a cheap compile
    v0 = jnp.asarray(1e20 * np.random.default_rng(1).uniform(-1, 1, (16, 16)), jnp.float32)
    sol = pdx.simulate(
        model, jnp.zeros_like(v0), v0, dt=1e-25, steps=4, save_every=2, max_energy_residual=0.5, allow_unstable=True, throw=False
    )
    assert np.isinf(float(sol.kinetic[0])) and np.isnan(float(sol.energy_residual[1]))
    assert np.all(np.isfinite(np.asarray(sol.u))) and np.all(np.isfinite(np.asarray(sol.v)))
    assert pdx.integrate.CHECKS[int(sol.bad_check)] == "max_energy_residual" and int(sol.first_bad_step) == 2
