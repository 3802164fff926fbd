"""The default energy alarm: the residual relative to the energy put in, which a runaway cannot inflate."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.integrate import _solution

N = 16


@pytest.fixture(scope="module")
def setup():
    material = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=1.5 / N)
    model = pdx.Model(material, pdx.Grid((N, N), 1.0 / N, boundary="periodic"))
    noise = 0.5 * float(material.critical_stretch(1.0 / N)) / N  # half the critical stretch over one spacing
    u0 = noise * jax.random.uniform(jax.random.PRNGKey(0), (N, N), minval=-1.0, maxval=1.0)
    return model, u0, float(eqx.filter_jit(lambda m: m.stable_time_step())(model))


def test_the_default_alarm_stops_an_unstable_step_at_the_first_save(setup):
    """2x the stable step (allow_unstable=True): with no bound passed, the run stops naming the first save."""
    model, u0, dt = setup
    kw = dict(dt=2.0 * dt, steps=200, save_every=20, allow_unstable=True)
    off = pdx.simulate(model, u0, jnp.zeros_like(u0), max_energy_residual=None, **kw)
    residual = np.abs(np.asarray(off.energy_residual))
    expected = 20 * int(np.argmax(residual > pdx.integrate.MAX_ENERGY_RESIDUAL))
    assert expected > 0 and residual.max() > 1e3  # energy from nothing: many times what was put in
    with pytest.raises(pdx.RunError, match=rf"step {expected} \(t = .* s\): the energy residual .* passed max_energy_residual"):
        pdx.simulate(model, u0, jnp.zeros_like(u0), **kw)


@pytest.mark.parametrize("off", [None, math.inf])
def test_none_and_inf_turn_the_alarm_off(setup, off):
    model, u0, dt = setup
    sol = pdx.simulate(
        model, u0, jnp.zeros_like(u0), dt=2.0 * dt, steps=200, save_every=20, allow_unstable=True, max_energy_residual=off
    )
    assert bool(sol.healthy) and np.abs(np.asarray(sol.energy_residual)).max() > 1.0


def test_a_stable_step_near_the_limit_stays_below_the_default(setup):
    """0.999 of the stable step, noise of half the critical stretch: Verlet's bounded energy error only."""
    model, u0, dt = setup
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), dt=0.999 * dt, steps=2000, save_every=100)
    assert bool(sol.healthy) and np.abs(np.asarray(sol.energy_residual)).max() < pdx.integrate.MAX_ENERGY_RESIDUAL


def test_a_runaway_under_a_constant_force_reads_its_round_off(setup):
    """A uniform force from rest on a periodic plate: rigid motion u = b t^2 / (2 rho), integrated exactly.

    Energy put in = work of the force = W(t) = K(t); the residual is round-off (1e-12, float64).
    """
    model, u0, dt = setup
    zero = jnp.zeros_like(u0)
    sol = pdx.simulate(model, zero, zero, dt=0.5 * dt, steps=400, save_every=40, body_force=jnp.full((N, N), 3.0))
    np.testing.assert_allclose(sol.energy_scale[1:], sol.work[1:], rtol=1e-12)
    np.testing.assert_allclose(sol.energy_scale[1:], sol.kinetic[1:], rtol=1e-12)
    assert np.abs(np.asarray(sol.energy_residual)).max() < 1e-12


def test_a_run_at_rest_without_load_reads_zero_against_the_floor(setup):
    model, u0, dt = setup
    zero = jnp.zeros_like(u0)
    sol = pdx.simulate(model, zero, zero, dt=0.5 * dt, steps=20, save_every=10)
    np.testing.assert_array_equal(sol.energy_scale, np.finfo(np.float64).tiny)
    np.testing.assert_array_equal(sol.energy_residual, 0.0)


def test_energy_input_matches_the_in_loop_scale(setup):
    """The series of Solution.energy_scale and the in-loop check divide by the same put-in energy."""
    model, u0, dt = setup
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), dt=2.0 * dt, steps=60, save_every=20, allow_unstable=True, throw=False)
    expected = 20 * int(np.argmax(np.abs(np.asarray(sol.energy_residual)) > 1.0))
    assert int(sol.first_bad_step) == expected and float(sol.bad_value) == pytest.approx(
        float(sol.energy_residual[expected // 20])
    )
    start = _solution.initial_input(sol.kinetic[0], sol.potential[0], sol.work[0])
    assert float(start[0]) == float(sol.energy_scale[0])


def test_a_ramped_load_on_a_plug_is_not_diluted_by_its_runaway():
    """A force ramped on a disk inside a Dirichlet plate (the nucleation set-up, small): the old scale, the
    largest energy present over the whole run, reads the early fracture error smaller by the runaway's growth."""
    grid = pdx.Grid((24, 24), 1.0 / 24, boundary="dirichlet")
    model = pdx.Model(pdx.Material(pdx.Exponential(1.0, 0.01), pdx.Linear(), horizon=1.5 / 24), grid)
    x = grid.coordinates()
    disk = (jnp.hypot(x[..., 0] - 0.5, x[..., 1] - 0.5) < 0.15).astype(jnp.float64)
    dt = 0.4 * float(eqx.filter_jit(lambda m: m.stable_time_step())(model))
    load = lambda t, x: 40.0 * jnp.minimum(t / (100 * dt), 1.0) * disk
    zero = jnp.zeros(grid.shape)
    sol = pdx.simulate(model, zero, zero, dt=dt, steps=1000, save_every=50, body_force=load)
    parts = np.abs(np.stack([sol.kinetic, sol.potential, sol.work, sol.load_work, sol.collar_work]))
    balance = np.asarray(sol.total_energy - sol.total_energy[0] + sol.load_work - sol.collar_work)
    old = np.abs(balance / parts.max()).max()
    assert float(np.abs(np.asarray(sol.u)).max()) > 10 * float(np.abs(np.asarray(sol.u[2])).max())  # it runs away
    assert np.abs(np.asarray(sol.energy_residual)).max() > 3 * old


def test_scenes_and_the_command_line_take_the_limits_and_inf_turns_them_off():
    from peridax import scene
    from peridax.cli._execute import _limits
    from peridax.scene import SceneError

    off = scene.load("standing_wave", ("health.max_energy_residual=inf", "health.max_displacement=2.0"))
    assert off.simulate_kwargs()["max_energy_residual"] == math.inf and off.simulate_kwargs()["max_displacement"] == 2.0
    assert _limits(off.build().limits) == "max_energy_residual off, max_displacement = 2"
    assert _limits({}) == "max_energy_residual = 1 (default)"
    with pytest.raises(SceneError, match="health.max_energy_residual.*> 0, or inf"):
        scene.load("standing_wave", ("health.max_energy_residual=0",))


def test_the_default_alarm_stops_a_nonlinear_blow_up_at_0_999_of_the_stable_step():
    """Noise of u = 0.5 s_c (m) on 16^2 at 0.999 of the stable step: max |u| grows 0.02 -> 135 m in 2000
    steps (measured) while the run reported healthy; the default alarm names the first save past 1."""
    material = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / N)
    model = pdx.Model(material, pdx.Grid((N, N), 1.0 / N))
    u0 = 0.5 * float(material.critical_stretch(1.0 / N)) * jax.random.uniform(jax.random.PRNGKey(0), (N, N), minval=-1, maxval=1)
    dt = 0.999 * float(eqx.filter_jit(lambda m: m.stable_time_step())(model))
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), dt=dt, steps=2000, save_every=100, throw=False)
    residual = np.abs(np.asarray(sol.energy_residual))
    expected = 100 * int(np.argmax(residual > 1.0))
    assert expected > 0 and int(sol.first_bad_step) == expected
    assert pdx.integrate.CHECKS[int(sol.bad_check)] == "max_energy_residual" and float(np.abs(sol.u[-1]).max()) > 1.0
