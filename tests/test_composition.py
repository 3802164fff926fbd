"""Composition matrix: every entry point x {notch, irreversible bonds, moving collar, float32} against ``simulate``.

Each cell runs one scene (16² dirichlet grid, a softening field, 10 steps, saves every 5) through
an entry point with one option and compares the saved fields with the single run
``pdx.simulate`` of the same model and option (``reference``), or checks that the entry point
refuses the option by name. ``simulate`` itself is checked to see each option (it changes the
run), so that an entry point dropping an option cannot pass. The decomposed run needs several
devices: its cells run in one fresh interpreter with 4 host CPU devices (as in
``tests/test_sharding.py``), which hands its saved fields back in a file; the launched 2-process run is
covered in ``tests/test_distributed.py`` (a notched decomposed run).
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import peridax as pdx

OPTIONS = ("notch", "irreversible", "collar", "float32")
STEPS, EVERY = 10, 5
EPS = 1.5 / 16  # 8 offsets, pad 1: 4 slabs of 4 rows on 4 devices
NOTCH = [[0.2, 0.45], [0.8, 0.55]]  # m: across every slab of the decomposed run
# float32 runs compiled differently from simulate's (another stencil, slab shapes): 10 steps of
# a softening field move float32 round-off (6e-8) by at most a few hundred ulps of the field's scale
FLOAT32_TOL = 1e-5
FLOAT64_TOL = 1e-12  # the same, in float64: paths compiled differently agree to round-off


def moving_collar(t, x):
    """A time-dependent collar: a shear ramp ``g(t, x) = 0.5 t (x - 1/2)`` (m, ``t`` in s)."""
    return 0.5 * t * (x[..., 0] - 0.5)


def case(option: str):
    """``(model, u0, v0, options)`` of the scene with one option (``"plain"``: none), at horizon ``EPS``."""
    material = pdx.Material(pdx.Exponential(1.0, 1e-3), pdx.Linear(), horizon=EPS, density=1.0)
    grid = pdx.Grid((16, 16), 1 / 16, "dirichlet")
    model = pdx.Model(material, grid, notch=NOTCH if option == "notch" else None)
    x = grid.coordinates()
    u0 = 0.05 * jnp.sin(np.pi * x[..., 0]) * jnp.sin(2 * np.pi * x[..., 1])
    v0 = 0.3 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.sin(np.pi * x[..., 1])
    if option == "float32":
        u0, v0 = u0.astype(jnp.float32), v0.astype(jnp.float32)
    options = {"irreversible": dict(irreversible=True), "collar": dict(boundary_displacement=moving_collar)}
    return model, u0, v0, options.get(option, {})


def time_step() -> float:
    """Half the plain model's stable step (s): stable for every case (a notch only softens)."""
    return 0.5 * float(case("plain")[0].stable_time_step())


def tolerance(option: str, scale: float) -> float:
    return (FLOAT32_TOL if option == "float32" else FLOAT64_TOL) * scale


@pytest.fixture(scope="module")
def dt():
    return time_step()


@pytest.fixture(scope="module")
def reference(dt):
    """``simulate``'s saved fields for every option and the plain scene (host arrays)."""
    out = {}
    for option in ("plain",) + OPTIONS:
        model, u0, v0, options = case(option)
        out[option] = np.asarray(pdx.simulate(model, u0, v0, dt=dt, steps=STEPS, save_every=EVERY, **options).saved)
    return out


@pytest.mark.parametrize("option", OPTIONS)
def test_simulate_sees_each_option(reference, option):
    ref, plain = reference[option], reference["plain"]
    scale = float(np.max(np.abs(plain)))
    if option == "float32":
        assert ref.dtype == np.float32 and plain.dtype == np.float64
        assert 0 < np.max(np.abs(ref - plain)) <= FLOAT32_TOL * scale  # float32 round-off, no more
    else:
        assert np.max(np.abs(ref - plain)) > 1e-3 * scale  # the option changes the run


@pytest.mark.parametrize("option", OPTIONS)
def test_simulate_chunks(reference, dt, option):
    """Chunks of ``EVERY`` steps are simulate's compiled run per save: bitwise the whole run."""
    model, u0, v0, options = case(option)
    chunks = list(pdx.integrate.simulate_chunks(model, u0, v0, dt=dt, chunks=STEPS // EVERY, steps_per_chunk=EVERY, **options))
    saved = np.concatenate([np.asarray(c.saved) for c in chunks])
    assert saved.dtype == reference[option].dtype
    np.testing.assert_array_equal(saved, reference[option])


@pytest.mark.parametrize("option", OPTIONS)
def test_sweep(reference, dt, option):
    """A sweep of one member with ``chunk=1`` runs simulate's own program: bitwise."""
    model, u0, v0, options = case(option)
    out = pdx.batch.sweep([model], u0, v0, dt=dt, steps=STEPS, save_every=EVERY, devices=1, chunk=1, **options)
    assert out.saved.dtype == reference[option].dtype
    np.testing.assert_array_equal(np.asarray(out.saved[0]), reference[option])


@pytest.mark.parametrize("option", OPTIONS)
def test_horizon_sweep(reference, dt, option):
    """Member 0 (``EPS``, 8 offsets) sums over the shared stencil of reach 2 (24), zero weight past its own: round-off."""
    model, u0, v0, options = case(option)
    notch = NOTCH if option == "notch" else None
    out = pdx.horizon_sweep(
        model.material, model.grid, [EPS, 1.25 / 16], u0, v0, dt=dt, steps=STEPS, save_every=EVERY, notch=notch, **options
    )
    ref = reference[option]
    assert out.saved.dtype == ref.dtype
    np.testing.assert_allclose(np.asarray(out.saved[0]), ref, rtol=0, atol=tolerance(option, float(np.max(np.abs(ref)))))


DECOMPOSED = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import peridax as pdx
    sys.path.insert(0, sys.argv[1])
    from test_composition import EVERY, OPTIONS, STEPS, case, time_step

    dt, out, fields = time_step(), {"devices": len(jax.devices())}, {}
    for option in OPTIONS:
        model, u0, v0, options = case(option)
        try:
            sol = pdx.batch.simulate_decomposed(model, u0, v0, dt=dt, steps=STEPS, save_every=EVERY, **options)
        except ValueError as e:
            out[option] = str(e)
        else:
            fields[option] = np.asarray(sol.saved)
    np.savez(sys.argv[2], **fields)
    print("RESULT" + json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def decomposed(tmp_path_factory):
    """The decomposed cells on 4 host CPU devices in a fresh interpreter: ``(saved fields, refusals)`` by option."""
    env = dict(
        os.environ,
        XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4".strip(),
        JAX_PLATFORMS="cpu",
        PYTHONPATH=str(Path(__file__).resolve().parents[1]),
    )
    here, saved = str(Path(__file__).resolve().parent), tmp_path_factory.mktemp("decomposed") / "saved.npz"
    proc = subprocess.run(
        [sys.executable, "-c", DECOMPOSED, here, str(saved)], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [s for s in proc.stdout.splitlines() if s.startswith("RESULT")][-1]
    return dict(np.load(saved)), json.loads(line[len("RESULT") :])


@pytest.mark.parametrize("option", ["notch", "float32"])
@pytest.mark.slow
def test_simulate_decomposed(decomposed, reference, option):
    """Each slab's kernel is compiled for the slab's shape: round-off from the single run."""
    fields, info = decomposed
    assert info["devices"] == 4 and option not in info, info.get(option)
    ref = reference[option]
    assert fields[option].dtype == ref.dtype
    np.testing.assert_allclose(fields[option], ref, rtol=0, atol=tolerance(option, float(np.max(np.abs(ref)))))


@pytest.mark.parametrize("option, name", [("irreversible", "irreversible"), ("collar", "boundary_displacement")])
def test_simulate_decomposed_refuses(decomposed, option, name):
    message = decomposed[1].get(option, "")
    assert name in message and "simulate_decomposed" in message and "use simulate or sweep" in message
