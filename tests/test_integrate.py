import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx

N = 24
# horizon ratio eps / h: the stencil (8 offsets at 1.5, 28 at 3) sets the compile time; no assertion here depends on it
M = 1.5


def model_of(boundary="periodic", influence=pdx.Linear(), fp0=1.0, finf=0.05, n=N, dtype=None):  # noqa: B008 (an immutable eqx.Module, safe to share)
    mat = pdx.Material(potential=pdx.Exponential(fp0=fp0, finf=finf), influence=influence, horizon=M / n, density=1.0)
    return pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, boundary=boundary))


def smooth_field(model, amplitude, seed=0):
    """A few wavelengths across the body, random phases and amplitudes."""
    x = model.grid.coordinates()
    key = jax.random.key(seed)
    u = jnp.zeros(model.grid.shape)
    for k, sub in enumerate(jax.random.split(key, 4)):
        a, p = jax.random.normal(sub, (2,))
        u = u + a * jnp.sin(2 * math.pi * ((k % 2 + 1) * x[..., 0] + (k // 2 + 1) * x[..., 1]) + p)
    return amplitude * u


def body_force(t, x):
    return 0.05 * jnp.cos(2.0 * t) * jnp.sin(2 * math.pi * x[..., 1])


def moving_collar(t, x):
    return 0.01 * jnp.sin(3.0 * t) * x[..., 0]


def residual_order(boundary, collar):
    model = model_of(boundary)
    u0 = smooth_field(model, 0.01)
    dt0 = float(model.stable_time_step())
    fractions = [0.4, 0.2, 0.1, 0.05]
    sizes = []
    for f in fractions:
        sol = pdx.simulate(
            model,
            u0,
            jnp.zeros_like(u0),
            dt=f * dt0,
            steps=2000,
            save_every=50,
            body_force=body_force,
            boundary_displacement=collar,
        )
        sizes.append(float(jnp.max(jnp.abs(sol.energy_residual))))
    order = np.polyfit(np.log(fractions), np.log(sizes), 1)[0]
    print(f"\n{boundary}: max |energy residual| over 2000 steps at dt/dt_stable = {fractions}: {sizes}; order {order:.3f}")
    return order


def test_energy_balance_is_second_order_with_a_time_dependent_body_force():
    assert residual_order("periodic", None) == pytest.approx(2.0, abs=0.2)


def test_energy_balance_closes_with_a_moving_collar():
    assert residual_order("dirichlet", moving_collar) == pytest.approx(2.0, abs=0.2)


@pytest.mark.slow
@pytest.mark.parametrize("boundary,collar", [("periodic", None), ("dirichlet", moving_collar)])
def test_no_energy_drift_over_long_runs(boundary, collar):
    model = model_of(boundary, n=16)
    u0 = smooth_field(model, 0.01)
    sol = pdx.simulate(
        model,
        u0,
        jnp.zeros_like(u0),
        dt=0.5 * model.stable_time_step(),
        steps=20000,
        save_every=20,
        body_force=body_force,
        boundary_displacement=collar,
    )
    r = np.abs(np.asarray(sol.energy_residual))
    half = len(r) // 2
    print(f"\n{boundary}: max residual first half {r[:half].max():.3e}, second half {r[half:].max():.3e}")
    assert r[half:].max() <= 1.5 * r[:half].max()


@pytest.mark.slow
@pytest.mark.parametrize("influence", [pdx.Constant(), pdx.Linear()])
def test_stability_limit(influence):
    model = model_of(influence=influence, n=16)
    # linear regime: amplitude 1e-6 of the critical stretch, white noise so every mode is present
    u0 = 1e-6 * float(model.material.critical_stretch(model.grid.spacing)) * jax.random.normal(jax.random.key(3), (16, 16))
    dt = float(model.stable_time_step())
    stable = pdx.simulate(model, u0, jnp.zeros_like(u0), dt=0.98 * dt, steps=20000, save_every=1000)
    growth = float(jnp.max(jnp.abs(stable.u[-1])) / jnp.max(jnp.abs(u0)))
    assert growth < 10, growth
    with pytest.raises(ValueError, match="stable_time_step"):
        pdx.simulate(model, u0, jnp.zeros_like(u0), dt=1.05 * dt, steps=10)
    with pytest.raises(pdx.RunError, match="max_energy_residual"):  # the default energy alarm stops it (the stable run's program)
        pdx.simulate(model, u0, jnp.zeros_like(u0), dt=1.05 * dt, steps=20000, save_every=1000, allow_unstable=True)
    unstable = pdx.simulate(
        model, u0, jnp.zeros_like(u0), dt=1.05 * dt, steps=200, save_every=200, allow_unstable=True, max_energy_residual=None
    )
    assert float(jnp.max(jnp.abs(unstable.u[-1])) / jnp.max(jnp.abs(u0))) > 1e3


def final_scalar(fp0, finf, u0, steps=100):
    model = model_of(fp0=fp0, finf=finf, n=16)
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), dt=0.01, steps=steps, save_every=steps)
    return jnp.sum(sol.u[-1] ** 3) + sol.potential[-1]


def test_gradients_match_finite_differences():
    model = model_of(n=16)
    # amplitude of the critical stretch: the softening branch (and so finf) matters
    u0 = smooth_field(model, 2 * float(model.material.critical_stretch(model.grid.spacing)) / (2 * math.pi / 16))
    g_fp0, g_finf, g_u0 = jax.grad(final_scalar, argnums=(0, 1, 2))(1.0, 0.05, u0)
    fd = lambda f, h: (f(h) - f(-h)) / (2 * h)  # noqa: E731
    assert float(g_fp0) == pytest.approx(float(fd(lambda d: final_scalar(1.0 + d, 0.05, u0), 1e-5)), rel=1e-6)
    assert float(g_finf) == pytest.approx(float(fd(lambda d: final_scalar(1.0, 0.05 + d, u0), 1e-7)), rel=1e-6)
    direction = jax.random.normal(jax.random.key(1), u0.shape)
    assert float(jnp.vdot(g_u0, direction)) == pytest.approx(
        float(fd(lambda d: final_scalar(1.0, 0.05, u0 + d * direction), 1e-6)), rel=1e-6
    )


def test_vmap_over_fp0_equals_a_loop_and_no_retrace():
    model = model_of(n=16)
    u0 = smooth_field(model, 0.01)
    fp0s = jnp.array([0.8, 1.0, 1.2])
    batched = jax.vmap(lambda a: final_scalar(a, 0.05, u0))(fp0s)
    looped = jnp.stack([final_scalar(a, 0.05, u0) for a in fp0s])
    np.testing.assert_allclose(batched, looped, rtol=1e-13)

    traces = []

    def counting_force(t, x):
        traces.append(1)
        return jnp.zeros(x.shape[:-1])

    def run(fp0):
        m = model_of(fp0=fp0, n=16)
        return pdx.simulate(m, u0, jnp.zeros_like(u0), dt=0.01, steps=10, body_force=counting_force).u[-1]

    run(1.0)
    after_first = len(traces)
    run(1.3)
    run(0.7)
    assert len(traces) == after_first  # new parameter values reuse the compiled run


def test_float32_agrees_with_float64():
    """Below critical stretch the dynamics is smooth, and float32 tracks float64 (past critical, bond
    softening amplifies round-off like any unstable motion, so no precision would agree there)."""
    model = model_of(n=16)
    u0 = smooth_field(model, 0.05 * float(model.material.critical_stretch(model.grid.spacing)) * 16 / (2 * math.pi))
    dt = 0.5 * float(model.stable_time_step())
    runs = [
        pdx.simulate(model, u0.astype(d), jnp.zeros_like(u0, d), dt=dt, steps=1000, save_every=1000)
        for d in (jnp.float32, jnp.float64)
    ]
    assert runs[0].u.dtype == jnp.float32 and runs[1].u.dtype == jnp.float64
    err = float(jnp.max(jnp.abs(runs[0].u[-1] - runs[1].u[-1])) / jnp.max(jnp.abs(runs[1].u[-1])))
    print(f"\nfloat32 vs float64 after 1000 steps: max relative difference {err:.2e}")
    assert err < 1e-4


def test_body_force_array_and_saves():
    model = model_of(n=16)
    u0 = jnp.zeros(model.grid.shape)
    b = 0.1 * jnp.ones(model.grid.shape)
    sol = pdx.simulate(model, u0, u0, dt=0.01, steps=20, save_every=5, body_force=b)
    assert sol.u.shape == (5, 16, 16) and sol.t.shape == (5,)
    np.testing.assert_allclose(sol.t, 0.01 * np.arange(0, 21, 5), rtol=1e-14)
    # a uniform force on a periodic body accelerates it rigidly: u = b t^2 / (2 rho), exactly for Verlet
    np.testing.assert_allclose(sol.u[-1], 0.1 * 0.2**2 / 2, rtol=1e-12)


def test_blow_up_is_reported_with_its_step():
    """A load that turns non-finite at t = 0.5 (step 50 at dt = 0.01) is caught at that step."""
    model = model_of(n=16)
    u0 = jnp.zeros((16, 16))

    def poisoned(t, x):
        return jnp.where(t > 0.495, jnp.nan, 0.0) * jnp.ones(x.shape[:-1])

    with pytest.raises(pdx.RunError, match="step 50 "):
        pdx.simulate(model, u0, u0, dt=0.01, steps=100, save_every=100, body_force=poisoned)
    sol = pdx.simulate(model, u0, u0, dt=0.01, steps=100, save_every=100, body_force=poisoned, throw=False)
    assert int(sol.first_bad_step) == 50 and not bool(sol.healthy)


BAD = [
    (dict(u0=jnp.zeros((15, 16))), ValueError, "u0"),
    (dict(v0=jnp.zeros((16, 17))), ValueError, "v0"),
    (dict(u0=jnp.full((16, 16), jnp.nan)), ValueError, "u0"),
    (dict(v0=jnp.full((16, 16), jnp.inf)), ValueError, "v0"),
    (dict(dt=0.0), ValueError, "dt"),
    (dict(dt=-0.01), ValueError, "dt"),
    (dict(dt=float("nan")), ValueError, "dt"),
    (dict(steps=0), ValueError, "steps"),
    (dict(steps=2.5), TypeError, "steps"),
    (dict(steps=10, save_every=3), ValueError, "save_every"),
    (dict(save_every=0), ValueError, "save_every"),
    (dict(body_force=jnp.zeros((3, 3))), ValueError, "body_force"),
    (dict(boundary_displacement=moving_collar), ValueError, "dirichlet"),
]


@pytest.mark.parametrize("bad,exc,match", BAD)
def test_bad_simulate_input(bad, exc, match):
    model = model_of(n=16)
    kwargs = dict(u0=jnp.zeros((16, 16)), v0=jnp.zeros((16, 16)), dt=0.01, steps=10, save_every=1) | bad
    with pytest.raises(exc, match=match):
        pdx.simulate(model, kwargs.pop("u0"), kwargs.pop("v0"), **kwargs)


@functools.cache  # two tests read the dirichlet runs: one compile and run of each
def _irreversible_runs(boundary, collar):
    """One irreversible simulate of 40 steps and the same run as 4 chunks of 10 (bonds break: history > 0)."""
    from peridax.integrate._chunks import concatenate

    model = model_of(boundary, n=16)
    u0 = smooth_field(model, 0.05)
    dt = 0.5 * float(model.stable_time_step())
    kw = dict(dt=dt, irreversible=True, boundary_displacement=collar)
    whole = pdx.simulate(model, u0, jnp.zeros_like(u0), steps=40, save_every=10, **kw)
    parts = list(pdx.integrate.simulate_chunks(model, u0, jnp.zeros_like(u0), chunks=4, steps_per_chunk=10, **kw))
    assert int(jnp.sum(whole.history > 0)) > 0
    return model, u0, kw, whole, parts, concatenate(parts)


def test_irreversible_chunks_equal_one_simulate_bitwise_on_a_dirichlet_grid():
    """Same arithmetic per step (no rigid split on dirichlet grids): state, energies and history bit for bit;
    the collar work is re-summed on the host across chunks (round-off)."""
    _, _, _, whole, _, chunked = _irreversible_runs("dirichlet", moving_collar)
    for name in ("t", "u", "v", "kinetic", "potential", "dissipated", "history"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name), err_msg=name)
    np.testing.assert_allclose(chunked.collar_work, whole.collar_work, rtol=1e-13, atol=1e-18)


def test_irreversible_chunks_equal_one_simulate_to_round_off_on_a_periodic_grid():
    """Each chunk re-splits off the rigid motion of its own start state: equal to round-off (float64)."""
    _, _, _, whole, _, chunked = _irreversible_runs("periodic", None)
    for name in ("u", "v", "kinetic", "potential", "dissipated", "history"):
        scale = float(jnp.max(jnp.abs(getattr(whole, name))))
        np.testing.assert_allclose(getattr(chunked, name), getattr(whole, name), rtol=0, atol=1e-13 * scale, err_msg=name)


def _from_chunk_2(model, done, **kw):
    """The chunks 2 and 3 of a run of 4 chunks of 10 steps, restarted from the end of chunk 1 (``done``) with its work."""
    work = (done.load_work[-1], done.collar_work[-1])
    return pdx.integrate.simulate_chunks(
        model, done.u[-1], done.v[-1], chunks=4, steps_per_chunk=10, start_chunk=2, work_so_far=work, **kw
    )


def test_irreversible_chunked_restart_with_saved_history_is_bitwise():
    """A restart at chunk 2 from the saved (u, v, history) computes the uninterrupted chunked run bit for bit."""
    model, _, kw, _, parts, _ = _irreversible_runs("dirichlet", moving_collar)
    done = parts[1]
    rest = list(_from_chunk_2(model, done, history0=done.history, **kw))
    for new, old in zip(rest, parts[2:]):
        for name in ("t", "u", "v", "potential", "dissipated", "history", "collar_work"):
            np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)
    reversible = next(_from_chunk_2(model, done, dt=kw["dt"], boundary_displacement=moving_collar))
    assert reversible.history is None and not np.array_equal(reversible.u, rest[0].u)  # the history matters


def test_sweep_takes_simulate_options_and_equals_simulate():
    """A moving collar and a health bound through a one-member sweep: simulate's saves, energies and work
    (the same stepper under vmap; equal to round-off, float64)."""
    model = model_of("dirichlet", n=12)
    u0 = smooth_field(model, 0.01)
    dt = 0.5 * float(model.stable_time_step())
    kw = dict(dt=dt, steps=20, save_every=10, boundary_displacement=moving_collar, max_displacement=1.0)
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), **kw)
    swept = pdx.batch.sweep([model], u0, jnp.zeros_like(u0), save="state", **kw)
    assert swept.u.shape == (1,) + sol.u.shape and bool(swept.healthy[0])
    for name in ("u", "v", "kinetic", "potential", "collar_work"):
        ref = np.asarray(getattr(sol, name))
        np.testing.assert_allclose(getattr(swept, name)[0], ref, rtol=0, atol=1e-13 * float(np.max(np.abs(ref))), err_msg=name)
    # the residual is already relative to the energy scale: round-off of the energies is ~1e-16 of it
    np.testing.assert_allclose(swept.energy_residual[0], sol.energy_residual, rtol=0, atol=1e-13)
