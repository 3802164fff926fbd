"""Small-horizon limit: sweeps by vmap, the local reference, exact modes, compatible quadrature, convergence."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx
from peridax.batch import _sweep as _sweep

STEPS, EVERY = 40, 20


def _material(eps, influence=None, finf=1.0):
    return pdx.Material(pdx.Exponential(1.0, finf), influence or pdx.Constant(), horizon=eps, density=1.0)


@pytest.fixture(scope="module")
def grid16():
    return pdx.Grid((16, 16), 1 / 16, "periodic")


@pytest.fixture(scope="module")
def model16(grid16):
    return pdx.Model(_material(1.5 / 16), grid16)  # 8 stencil offsets: a cheap compile for every test that runs it


@pytest.fixture(scope="module")
def field16(grid16):
    x = grid16.coordinates()
    u0 = 0.05 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.cos(4 * np.pi * x[..., 1])
    return u0, 0.3 * jnp.cos(2 * np.pi * x[..., 1])


# -- sweeps ------------------------------------------------------------------


@pytest.mark.slow
def test_horizon_sweep_equals_separate_runs(grid16, field16):
    mat = _material(0.1, pdx.Linear(), finf=1e-3)  # softening: bonds pass the critical stretch
    horizons = [1.1 / 16, 1.25 / 16, 1.5 / 16, 1.75 / 16]  # two stencils (4 and 8 offsets), two members each
    singles = [pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(e)), grid16) for e in horizons]
    dt = 0.5 * min(float(_sweep.stable_steps(_sweep.stack_models([m]))[0]) for m in singles)
    res = pdx.horizon_sweep(mat, grid16, horizons, *field16, dt=dt, steps=STEPS, save_every=EVERY)
    assert res.saved.shape == (4, STEPS // EVERY + 1, 16, 16)
    for i, m in enumerate(singles):  # dt is stable (checked by the sweep): skip simulate's eager check
        sol = pdx.simulate(m, *field16, dt=dt, steps=STEPS, save_every=EVERY, allow_unstable=True)
        np.testing.assert_allclose(res.saved[i], sol.u, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(sol.u))))
        np.testing.assert_allclose(res.t[i], sol.t, rtol=1e-14)
    past = jnp.abs(jnp.diff(res.saved[-1, -1], axis=0)) > float(mat.critical_stretch(grid16.spacing))
    assert bool(jnp.any(past))  # the comparison includes the nonlinear branch


@pytest.mark.slow
def test_irreversible_horizon_sweep_equals_separate_simulate_runs(grid16, field16):
    """Irreversible bonds through a horizon sweep: each member equals its own simulate(irreversible=True) to
    round-off (the sweep sums over the largest horizon's stencil, zero weight past the member's own)."""
    mat = _material(0.1, pdx.Linear(), finf=1e-3)
    horizons = [1.25 / 16, 1.5 / 16]  # two stencils (4 and 8 offsets)
    singles = [pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(e)), grid16) for e in horizons]
    dt = 0.5 * min(float(m.stable_time_step()) for m in singles)
    res = pdx.horizon_sweep(
        mat, grid16, horizons, *field16, dt=dt, steps=STEPS, save_every=EVERY, save="state", irreversible=True
    )
    assert res.u.shape == (2, STEPS // EVERY + 1, 16, 16) and res.history.shape[0] == 2
    for i, m in enumerate(singles):
        sol = pdx.simulate(m, *field16, dt=dt, steps=STEPS, save_every=EVERY, irreversible=True)
        assert float(sol.dissipated[-1]) > 0  # bonds broke
        for name in ("u", "v", "kinetic", "potential", "dissipated"):
            ref = getattr(sol, name)
            np.testing.assert_allclose(
                getattr(res, name)[i], ref, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(ref))), err_msg=name
            )


NOTCH = [[0.2, 0.45], [0.75, 0.55]]  # m: across several rows and columns of the 16² grid


def test_notched_horizon_sweep_equals_separate_notched_runs(grid16, field16):
    """One notch for every horizon: each member cuts it on the shared stencil, as its own notched model does."""
    mat = _material(0.1, pdx.Linear(), finf=1e-3)
    horizons = [1.25 / 16, 1.5 / 16]  # two stencils (4 and 8 offsets)
    singles = [pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(e)), grid16, notch=NOTCH) for e in horizons]
    dt = 0.5 * min(float(m.stable_time_step()) for m in singles)
    res = pdx.horizon_sweep(mat, grid16, horizons, *field16, dt=dt, steps=STEPS, save_every=EVERY, notch=NOTCH)
    for i, m in enumerate(singles):
        sol = pdx.simulate(m, *field16, dt=dt, steps=STEPS, save_every=EVERY)
        plain = pdx.simulate(eqx.tree_at(lambda md: md.bonds.intact, m, None), *field16, dt=dt, steps=STEPS, save_every=EVERY)
        scale = float(jnp.max(jnp.abs(sol.u)))
        # the member sums over the larger stencil, zero weight past its own horizon: round-off
        np.testing.assert_allclose(res.saved[i], sol.u, rtol=0, atol=1e-12 * scale)
        assert float(jnp.max(jnp.abs(plain.u - sol.u))) > 1e-3 * scale  # the notch changes the run


@pytest.mark.parametrize(
    "notch, message",
    [
        ([[0.2, 0.5]], "notch must be an array of n >= 2 vertices"),
        ([[2.0, 2.0], [3.0, 3.0]], "notch must cross the body"),
        ([[0.2, 0.5], [0.2, 0.5]], "notch must be vertices with no two consecutive equal"),
        ("a notch", "notch must be a polyline"),
    ],
)
def test_horizon_sweep_refuses_a_bad_notch(grid16, field16, notch, message):
    with pytest.raises((ValueError, TypeError)) as info:
        pdx.horizon_sweep(_material(0.1), grid16, [1.25 / 16, 1.5 / 16], *field16, dt=1e-3, steps=2, notch=notch)
    assert message in str(info.value) and "horizon_sweep" in str(info.value)


@pytest.mark.slow
def test_parameter_sweep_equals_loop(model16, field16):
    fp0, finf, rho, amp = [1.0, 1.3, 0.8], [0.02, 0.05, 1.0], [1.0, 1.5, 0.7], [1.0, 0.5, 2.0]
    coeffs = [[1.0, 0.0], [1.0, -1.0], [0.5, 0.5]]
    model = pdx.Model(
        eqx.tree_at(lambda m: m.material.influence, model16, pdx.Polynomial([1.0, 0.0])).material,
        model16.grid,
        "partial_area_compatible",
    )
    dt = 0.4 * float(model.stable_time_step()) * math.sqrt(0.7 / 1.3)
    res = pdx.batch.parameter_sweep(
        model,
        *field16,
        dt=dt,
        steps=STEPS,
        save_every=EVERY,
        fp0=fp0,
        finf=finf,
        density=rho,
        influence_coeffs=coeffs,
        amplitude=amp,
        save="uv",
    )
    for i in range(3):
        mat = pdx.Material(pdx.Exponential(fp0[i], finf[i]), pdx.Polynomial(coeffs[i]), model.material.horizon, rho[i])
        one = pdx.Model(mat, model.grid, "partial_area_compatible")
        np.testing.assert_allclose(one.shear_modulus, mat.shear_modulus, rtol=1e-13)
        u0, v0 = (amp[i] * x for x in field16)
        loop = pdx.batch.sweep([one], u0, v0, dt=dt, steps=STEPS, save_every=EVERY, save="uv")
        for a, b in zip(res.saved, loop.saved):
            np.testing.assert_allclose(a[i], b[0], rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(b[0]))))


def test_pair_sweep_compiles_once_per_shape():
    mat = _material(0.1, pdx.Linear(), finf=0.01)
    grids = [pdx.Grid((16, 16), 1 / 16), pdx.Grid((20, 20), 1 / 20), pdx.Grid((16, 16), 1 / 12)]
    horizons = [1.5 * g.spacing for g in grids]

    def initial(g):
        x = g.coordinates() / g.extent[0]
        return 0.02 * g.extent[0] * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1]), jnp.zeros(g.shape)

    dts = [0.3 * g.spacing for g in grids]
    compiled = _sweep._run_batch.for_backend(jax.default_backend())._cached  # equinox's filter_jit wraps one jax.jit
    before = compiled._cache_size()
    out = pdx.batch.pair_sweep(mat, grids, horizons, initial, dt=dts, steps=STEPS, save_every=EVERY)
    assert compiled._cache_size() - before == 2  # shapes (16, 16) and (20, 20)
    direct = pdx.Model(eqx.tree_at(lambda m: m.horizon, mat, jnp.asarray(horizons[2])), grids[2])
    sol = pdx.simulate(direct, *initial(grids[2]), dt=dts[2], steps=STEPS, save_every=EVERY, allow_unstable=True)
    np.testing.assert_allclose(out[2].saved, sol.u, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(sol.u))))
    assert out[0].saved.shape == (STEPS // EVERY + 1, 16, 16) and out[1].saved.shape[1:] == (20, 20)


def test_saves_reduced_to_a_norm(model16, field16):
    dt = 0.5 * float(_sweep.stable_steps(_sweep.stack_models([model16]))[0])
    full = pdx.batch.sweep([model16], *field16, dt=dt, steps=STEPS, save_every=EVERY)
    norm = pdx.batch.sweep([model16], *field16, dt=dt, steps=STEPS, save_every=EVERY, save="norm")
    np.testing.assert_allclose(
        norm.saved[0], jnp.sqrt(model16.grid.cell_area * jnp.sum(full.saved[0] ** 2, axis=(1, 2))), rtol=1e-13
    )
    est = [pdx.batch.sweep_memory(model16, 4, steps=STEPS, save_every=EVERY, save=s) for s in ("u", "norm")]
    # the saves counted are the arrays the sweep returns, for 4 members; the state is u0 and v0
    assert est[0].saves == 4 * full.saved.nbytes and est[1].saves == 4 * norm.saved.nbytes
    assert est[0].state == est[1].state == 4 * (field16[0].nbytes + field16[1].nbytes + 1024)  # + 1 KiB of scalars


# (grid, batch, chunk, save, irreversible): two grid sizes and two batch sizes, one vmap and
# lax.map-ped chunks, and an irreversible run (its bond history and the copies the loop keeps)
MEMORY_CASES = [
    (16, 2, None, "u", False),
    (16, 6, 2, "norm", False),
    (32, 2, 1, "u", False),
    (32, 6, None, "u", False),
    (16, 2, 1, "u", True),
]


@pytest.mark.parametrize(("n", "batch", "chunk", "save", "irreversible"), MEMORY_CASES)
def test_sweep_memory_tracks_the_compiled_programs_buffers(n, batch, chunk, save, irreversible):
    """sweep_memory against XLA's own buffer analysis of what sweep compiles: 1.0x to 1.5x (it is a refusal threshold).

    Never under; the margin covers XLA's buffer reuse, which varies with the save kind and the grid.
    """
    grid = pdx.Grid((n, n), 1 / n, "periodic")
    models = [pdx.Model(_material(1.5 / n, finf=1.0 + 0.1 * i), grid) for i in range(batch)]
    u0 = pdx.limit.standing_wave(grid, (1, 1), 1e-3)
    kwargs = dict(dt=1e-3, steps=STEPS, save_every=EVERY // 2, save=save, chunk=chunk, devices=1, irreversible=irreversible)
    measured = _sweep.compiled_memory(models, u0, 0 * u0, **kwargs)
    stacked = pdx.batch.stack_models(models)
    live = _sweep.auto_chunk(models[0], batch, u0.dtype, "cpu") if chunk is None else chunk
    est = pdx.batch.sweep_memory(
        stacked, batch, steps=STEPS, save_every=EVERY // 2, save=save, chunk=live, irreversible=irreversible
    )
    assert 1.0 <= est.total / measured <= 1.5, (est, measured)


# -- exact modes and the local reference -------------------------------------------


def test_discrete_eigenmode_is_exact(model16, field16):
    """Verlet on the linearized discrete operator reproduces cos(W t) phi with sin(W dt/2) = w_h dt/2."""
    amp, mode = 1e-8, (1, 2)  # z = fp0 s / finf ~ 1e-14: linear to round-off
    dt = 0.9 * float(_sweep.stable_steps(_sweep.stack_models([model16]))[0])
    u0 = pdx.limit.standing_wave(model16.grid, mode, amp)
    res = pdx.batch.sweep([model16], u0, jnp.zeros_like(u0), dt=dt, steps=STEPS, save_every=EVERY)
    exact = pdx.limit.eigenmode_solution(model16, mode, amp, res.t[0], dt=dt)
    assert float(jnp.max(jnp.abs(res.saved[0] - exact))) < 1e-12 * amp
    f = pdx.limit.mode_frequencies(model16, mode, dt)
    assert float(f.stepped) > float(f.discrete) and float(f.nonlocal_) < float(f.local)


@pytest.mark.parametrize("cracked", [False, True])
def test_local_reference_order_two_in_h(cracked):
    mat = _material(0.1)
    c, errors, hs = float(mat.wave_speed), [], [1 / 16, 1 / 32, 1 / 64]
    for h in hs:
        n = round(1 / h)
        grid = pdx.Grid((n, n), h)
        x = np.asarray(grid.coordinates())
        if cracked:  # two cracks across the torus; the Neumann mode of each strip
            inner = (x[..., 1] > 0.25) & (x[..., 1] < 0.75)
            phi = np.where(inner, 1.0, -1.0) * np.sin(2 * np.pi * x[..., 0]) * np.sin(2 * np.pi * x[..., 1])
            crack = [[(-1.0, 0.25), (2.0, 0.25)], [(-1.0, 0.75), (2.0, 0.75)]]
        else:
            phi, crack = np.asarray(pdx.limit.standing_wave(grid, (1, 1))), None
        local = pdx.limit.LocalModel(mat, grid, crack=crack)
        steps = 4 * n // 8
        dt = 0.25 / c / steps
        res = pdx.limit.local_reference(local, phi, np.zeros_like(phi), dt=dt, steps=steps, save_every=steps)
        exact = math.cos(c * 2 * np.pi * math.sqrt(2) * 0.25 / c) * phi
        errors.append(float(np.linalg.norm(res.saved[-1] - exact) / np.linalg.norm(exact)))
    rate = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 1.8 < rate < 2.2, (errors, rate)


def test_local_model_force_is_minus_grad_energy():
    mat = _material(0.1)
    mask = np.ones((12, 10), bool)
    mask[4:7, 3:5] = False
    for boundary in ("periodic", "dirichlet", "free"):
        grid = pdx.Grid((12, 10), 0.1, boundary, mask=mask)
        local = pdx.limit.LocalModel(mat, grid, crack=[(0.05, 0.52), (0.9, 0.52)])
        u = jax.random.normal(jax.random.PRNGKey(0), grid.shape) * jnp.asarray(mask)
        force, grad = jax.jit(lambda u: (local.force(u), jax.grad(local.energy)(u)))(u)  # noqa: B023 (called within this iteration)
        np.testing.assert_allclose(force, -grad * jnp.asarray(mask) / grid.cell_area, rtol=1e-12, atol=1e-12)


# -- asymptotic compatibility and convergence ---------------------------------------


@pytest.mark.parametrize("influence", [pdx.Constant(), pdx.Linear(), pdx.Polynomial([1.0, 0.0, -0.8])])
def test_compatible_quadrature_matches_shear_modulus(influence):
    for m in (1.2, 1.7, 3.0, 4.5):
        mat = pdx.Material(pdx.Arctan(2.0, 1.0), influence, horizon=m / 32)
        grid = pdx.Grid((32, 32), 1 / 32)
        plain = pdx.Model(mat, grid)
        compatible = pdx.Model(mat, grid, "partial_area_compatible")
        np.testing.assert_allclose(compatible.shear_modulus, mat.shear_modulus, rtol=1e-13)
        np.testing.assert_allclose(compatible.weights, plain.weights * (mat.shear_modulus / plain.shear_modulus), rtol=1e-13)


HORIZONS = [1 / 8, 1 / 16, 1 / 32]
STUDY = dict(time=0.3, saves=3, ratio=3.0, quadratures=("partial_area", "partial_area_compatible"))


@pytest.fixture(scope="module")
def linear_material():
    return pdx.Material(pdx.Exponential(1.0, 1.0), pdx.Linear(), horizon=0.1)


@pytest.fixture(scope="module")
def smooth_study(linear_material):
    return pdx.limit.convergence_study(linear_material, HORIZONS, data="mode", mode=(1, 1), **STUDY)


@pytest.mark.slow
def test_compatible_route_converges_at_order_two(smooth_study):
    err, rate = smooth_study.error[1], smooth_study.rate[1]
    assert np.all(np.abs(rate - 2.0) < 0.3), rate
    assert np.all(err[-1] < 0.01), err[-1]
    assert np.all(np.diff(err, axis=0) < 0)


def test_plain_rule_plateau_is_predicted_by_its_modulus(smooth_study):
    ratio = smooth_study.modulus_ratio[0]
    assert np.all(np.abs(ratio - ratio[0]) < 1e-12) and 0.9 < ratio[0] < 0.97  # m alone sets G_h / G
    measured, predicted = smooth_study.error[0, -1], smooth_study.plateau[0]
    assert np.all(np.abs(measured / predicted - 1) < 0.1), (measured, predicted)
    assert np.all(np.abs(smooth_study.rate[0]) < 0.5)  # a plateau, not convergence


def test_precracked_run_approaches_the_cracked_local_solution(linear_material):
    study = pdx.limit.convergence_study(linear_material, HORIZONS, data="precrack", mode=(1, 0), band=1.0, **STUDY)
    err = study.error[1, :, -1]  # compatible, at the last time, away from the eps-band
    assert np.all(np.diff(err) < 0), err
    print(f"precrack: errors {err}, measured rate {study.rate[1, -1]:.2f}")
    assert study.rate[1, -1] > 0.7


# -- bad input ----------------------------------------------------------------


def test_bad_input(grid16, model16, field16):
    mat = _material(0.1)
    with pytest.raises(ValueError, match="horizons must hold at least one"):
        pdx.horizon_sweep(mat, grid16, [], *field16, dt=1e-3, steps=2)
    with pytest.raises(ValueError, match=r"horizons\[1\] = 1 must lie in \[spacing, body size\)"):
        pdx.horizon_sweep(mat, grid16, [0.1, 1.0], *field16, dt=1e-3, steps=2)
    with pytest.raises(
        ValueError, match=r"the sweep needs about .* per device \(8 runs: .*\), more than memory_limit = 1 MiB; use fewer runs"
    ):
        pdx.batch.sweep([model16] * 8, *field16, dt=1e-3, steps=1000, memory_limit=2**20)
    with pytest.raises(ValueError, match="between 1 and the 1 visible devices"):
        pdx.batch.sweep([model16], *field16, dt=1e-3, steps=2, devices=2)
    with pytest.raises(ValueError, match="models must be a non-empty"):
        pdx.batch.sweep([], *field16, dt=1e-3, steps=2)
    other = pdx.Model(_material(3 / 16), grid16)
    with pytest.raises(ValueError, match="differs from models\\[0\\] in its static configuration"):
        pdx.batch.sweep([model16, other], *field16, dt=1e-3, steps=2)
    with pytest.raises(ValueError, match="exceeds its stable_time_step"):
        pdx.batch.sweep([model16], *field16, dt=1.0, steps=2)
    with pytest.raises(ValueError, match="one length"):
        pdx.batch.parameter_sweep(model16, *field16, dt=1e-3, steps=2, fp0=[1.0, 2.0], finf=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="fp0 must be finite and > 0"):
        pdx.batch.parameter_sweep(model16, *field16, dt=1e-3, steps=2, fp0=[1.0, -2.0])
    with pytest.raises(ValueError, match="one ratio"):
        pdx.batch.pair_sweep(
            mat, [pdx.Grid((16, 16), 1 / 16), pdx.Grid((16, 16), 1 / 20)], [2 / 16, 3 / 20], None, dt=1e-3, steps=2
        )
    with pytest.raises(ValueError, match="save must be one of"):
        pdx.batch.sweep([model16], *field16, dt=1e-3, steps=2, save="everything")
    with pytest.raises(ValueError, match="quadrature must be one of"):
        pdx.Model(mat, grid16, "compatible")


def test_sweep_is_differentiable(grid16):
    model = pdx.Model(_material(1.25 / 16), grid16)  # a small stencil: a cheap compile
    u0 = pdx.limit.standing_wave(grid16, (1, 1), 1e-3)
    direction = jax.random.normal(jax.random.PRNGKey(1), u0.shape)

    def final_norm(u0):
        return pdx.batch.sweep([model], u0, 0 * u0, dt=0.01, steps=STEPS, save_every=EVERY, save="norm").saved[0, -1]

    value_and_grad = jax.jit(jax.value_and_grad(final_norm))  # one program: the gradient and the values the difference reads
    slope = jnp.sum(value_and_grad(u0)[1] * direction)
    # central difference, error ~ step^2: 4e-6 relative at 1e-6, 4e-8 at 1e-7 (measured)
    fd = (value_and_grad(u0 + 1e-7 * direction)[0] - value_and_grad(u0 - 1e-7 * direction)[0]) / 2e-7
    np.testing.assert_allclose(slope, fd, rtol=1e-6)
