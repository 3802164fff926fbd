"""Sweeps sharded over devices and one run split by slabs, on 4 host CPU devices (in a subprocess).

The main test process has already initialized JAX with one device, so the
checks run in a fresh interpreter with ``--xla_force_host_platform_device_count=4``
and report their measurements as JSON.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SCRIPT = textwrap.dedent(
    """
    import json
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np
    import peridax as pdx

    out = {"devices": len(jax.devices())}
    grid = pdx.Grid((32, 32), 1 / 32, "periodic")
    x = grid.coordinates()
    u0 = 0.05 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.cos(2 * np.pi * x[..., 1]) \\
        + 0.03 * jnp.exp(-((x[..., 0] - 0.4) ** 2 + (x[..., 1] - 0.6) ** 2) / 0.01)
    v0 = jnp.zeros_like(u0)
    mat = pdx.Material(pdx.Exponential(1.0, 5e-3), pdx.Constant(), horizon=2 / 32)
    model = pdx.Model(mat, grid)
    dt = 0.5 * float(pdx.batch._sweep.stable_steps(pdx.batch.stack_models([model]))[0])

    # batch sharding: 4 members (fp0 swept; the last is `model`) over 4 devices, and 3 members padded to 4
    members = [pdx.Model(pdx.Material(pdx.Exponential(f, 5e-3), pdx.Constant(), horizon=2 / 32), grid)
               for f in (0.6, 0.8, 0.9, 1.0)]
    # chunk=1: every member runs the single-run arithmetic on one device or four (a vmapped chunk
    # may round differently, and this softening field amplifies round-off over 500 steps)
    one = pdx.batch.sweep(members, u0, v0, dt=dt, steps=500, save_every=250, devices=1, chunk=1)
    four = pdx.batch.sweep(members, u0, v0, dt=dt, steps=500, save_every=250)
    out["sharded_spec"] = str(four.saved.sharding.spec) if hasattr(four.saved, "sharding") else ""
    out["batch_diff"] = float(jnp.max(jnp.abs(four.saved - one.saved)))
    padded = pdx.batch.sweep(members[:3], u0, v0, dt=dt, steps=500, save_every=250)
    out["padded_shape"] = list(padded.saved.shape)
    out["padded_diff"] = float(jnp.max(jnp.abs(padded.saved - one.saved[:3])))
    try:
        pdx.batch.sweep(members[:3], u0, v0, dt=dt, steps=40, save_every=20, uneven="error")
    except ValueError as e:
        out["uneven_error"] = str(e)

    # domain decomposition: 500 steps, with bonds past their critical stretch
    single = one.saved[3]
    split = pdx.batch.simulate_decomposed(model, u0, v0, dt=dt, steps=500, save_every=250)
    out["scale"] = float(jnp.max(jnp.abs(single)))
    out["split_diff"] = float(jnp.max(jnp.abs(split.saved - single)))
    u = single[-1]
    eta = jnp.abs(jnp.roll(u, -1, axis=0) - u)
    out["softened_fraction"] = float(jnp.mean(eta > mat.critical_stretch(grid.spacing)))
    dirichlet = pdx.Model(mat, pdx.Grid((32, 24), 1 / 32, "dirichlet"))
    d_single = pdx.batch.sweep([dirichlet], u0[:, :24], v0[:, :24], dt=dt, steps=100, save_every=100, devices=1)
    d_split = pdx.batch.simulate_decomposed(dirichlet, u0[:, :24], v0[:, :24], dt=dt, steps=100, save_every=100, devices=2)
    out["dirichlet_diff"] = float(jnp.max(jnp.abs(d_split.saved - d_single.saved[0])))
    # run health from the slabs' own checks: a displacement bound passed in an unstable run (at step 10
    # on every slab, the largest value, 0.2164 against 0.2151 on the first, on the last), and an
    # overflow in the first step that also passes the bound (the non-finite check comes first)
    for name, fast, steps in (("bound", 3 * dt, 40), ("overflow", 1e160, 4)):
        kw = dict(dt=fast, steps=steps, save_every=steps, throw=False, allow_unstable=True, max_displacement=0.2)
        runs = (pdx.simulate(model, u0, v0, max_energy_residual=None, **kw),
                pdx.batch.simulate_decomposed(model, u0, v0, **kw))
        out[name] = [[int(s.first_bad_step), int(s.bad_check), repr(float(s.bad_value))] for s in runs]
    # a notched model: one cut crossing two slab boundaries, one across the periodic seam (the ring's halo)
    notch = [[[0.2, 0.5], [0.7, 0.55]], [[0.9, 0.3], [1.1, 0.35]]]
    notched = pdx.Model(mat, grid, notch=notch)
    kw = dict(dt=dt, steps=50, save_every=50)
    n_single = pdx.simulate(notched, u0, v0, **kw).saved
    n_split = pdx.batch.simulate_decomposed(notched, u0, v0, **kw).saved
    out["notch_diff"] = float(jnp.max(jnp.abs(n_split - n_single)))
    out["notch_effect"] = float(jnp.max(jnp.abs(n_split - pdx.simulate(model, u0, v0, **kw).saved)))
    out["notch_scale"] = float(jnp.max(jnp.abs(n_single)))
    # a mask (a void) on a periodic grid: the slabs cannot carry it, so the run is refused
    mask = np.ones(grid.shape, bool)
    mask[10:14, 10:20] = False
    masked = pdx.Model(mat, pdx.Grid((32, 32), 1 / 32, "periodic", mask))
    try:
        pdx.batch.simulate_decomposed(masked, u0 * mask, v0, **kw)
    except ValueError as e:
        out["mask_error"] = str(e)
    for name, shape in (("indivisible_error", (30, 32)), ("thin_error", (4, 32))):
        try:
            m = pdx.Model(mat, pdx.Grid(shape, 1 / 32, "periodic"))
            pdx.batch.simulate_decomposed(m, jnp.zeros(shape), jnp.zeros(shape), dt=dt, steps=2)
        except ValueError as e:
            out[name] = str(e)
    print("RESULT" + json.dumps(out))
    """
)


# every case reads one 4-device run in a child process (tens of seconds): in the full suite, not the quick subset
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def four_devices():
    env = dict(
        os.environ,
        XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4".strip(),
        JAX_PLATFORMS="cpu",
        PYTHONPATH=str(Path(__file__).resolve().parents[1]),
    )
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [s for s in proc.stdout.splitlines() if s.startswith("RESULT")][-1]
    return json.loads(line[len("RESULT") :])


def test_four_devices_visible(four_devices):
    assert four_devices["devices"] == 4


def test_sharded_batch_equals_unsharded(four_devices):
    assert four_devices["batch_diff"] <= 1e-15
    assert "batch" in four_devices["sharded_spec"]


def test_uneven_batch_is_padded_or_refused(four_devices):
    assert four_devices["padded_shape"] == [3, 3, 32, 32] and four_devices["padded_diff"] <= 1e-15
    assert "does not divide across 4 devices" in four_devices["uneven_error"]


def test_domain_decomposition_equals_single_device(four_devices):
    assert 0.01 < four_devices["softened_fraction"] < 0.9  # a nonlinear, softening field
    assert four_devices["split_diff"] <= 1e-12 * four_devices["scale"]
    assert four_devices["dirichlet_diff"] <= 1e-12 * four_devices["scale"]


def test_decomposed_run_health_is_the_whole_grids(four_devices):
    (step, check, value), split = four_devices["bound"]
    assert (step, check) == (10, 2) and float(value) > 0.2  # the bound, first passed at step 10
    assert split[:2] == [step, check]
    assert abs(float(split[2]) - float(value)) <= 1e-12 * float(value)  # the maximum over all slabs (fields to round-off)
    assert four_devices["overflow"] == [[1, 1, "nan"]] * 2  # non-finite before the bound, NaN kept


def test_decomposition_refuses_bad_device_counts(four_devices):
    assert "nx divisible by the device count" in four_devices["indivisible_error"]
    assert "of equal height >= the stencil width" in four_devices["thin_error"]


def test_decomposed_run_keeps_the_notch(four_devices):
    """Each slab cuts the bonds the notch cuts, also those reaching across slab boundaries and the periodic seam."""
    scale = four_devices["notch_scale"]
    assert four_devices["notch_diff"] <= 1e-12 * scale  # the slab kernel is compiled for the slab's shape: round-off
    assert four_devices["notch_effect"] > 1e-3 * scale  # and the notch changes the run


def test_decomposed_run_refuses_a_masked_grid(four_devices):
    message = four_devices.get("mask_error", "")
    assert "simulate_decomposed" in message and "mask" in message and "use simulate or sweep" in message
