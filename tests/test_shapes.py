"""The jaxtyping annotations of peridax, checked at run time: a workflow under jaxtyping's import hook (beartype).

The hook wraps every annotated function of peridax so that each call checks its arguments'
and results' dtypes and shapes (``Float[Array, "nx ny"]`` and the like). It runs in a child
process: the hook must be installed before peridax is imported, and the rest of the suite
keeps the plain (unchecked) functions.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

WORKFLOW = textwrap.dedent(
    """
    from jaxtyping import TypeCheckError, install_import_hook

    # the numeric tower of PEP 484 (an int is a float), as mypy reads the annotations
    with install_import_hook("peridax", "beartype.beartype(conf=beartype.BeartypeConf(is_pep484_tower=True))"):
        import peridax as pdx

    import jax
    import jax.numpy as jnp
    import numpy as np

    n = 8  # the smallest grid that holds the notch; a 2-node horizon keeps the stencil (and each compile) small
    mat = pdx.Material(pdx.Exponential(fp0=1.0, finf=0.05), pdx.Linear(), horizon=2.0 / n)
    periodic = pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, "periodic"))
    notched = pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, "dirichlet"), notch=[[-0.1, 0.5], [0.4, 0.5]])
    x = periodic.grid.coordinates()
    u = 0.01 * jnp.sin(2 * jnp.pi * x[..., 0])
    for model in (periodic, notched):
        float(model.energy(u)), model.force(u).shape, pdx.force(model, u).shape, float(pdx.energy(model, u))
    dt = 0.5 * float(notched.stable_time_step())
    pdx.simulate(notched, u, jnp.zeros_like(u), dt=dt, steps=4, save_every=2, irreversible=True)
    jax.grad(pdx.energy, argnums=1)(periodic, u).shape
    periodic.angular_frequency(jnp.array([[2 * np.pi, 0.0]]))
    mat.dispersion(jnp.array([1.0, 2.0]))
    pdx.damage(periodic, u), pdx.crack_length(periodic, u), pdx.lefm_energy(periodic, u)
    pdx.crack_set(notched, u, collar=jnp.zeros(notched.padded_shape))
    pdx.horizon_sweep(mat, periodic.grid, [1.5 / n, 2.0 / n], u, jnp.zeros_like(u), dt=0.4 * dt, steps=2, save="norm")
    pdx.calibrate(shear_modulus=1.0, wave_speed=1.0, energy_release_rate=0.01, horizon=0.1)
    try:
        periodic.force(jnp.zeros(n))
    except TypeCheckError as e:
        assert "parameter 'u'" in str(e), str(e)
    else:
        raise AssertionError("a 1-D displacement passed the shape check")
    print("checked")
    """
)


@pytest.mark.slow
def test_the_annotated_workflow_passes_jaxtypings_checks():
    # the checks are of dtypes and shapes, not of numbers: XLA's cheapest compile is enough
    fast_compile = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", "XLA_FLAGS": fast_compile}
    out = subprocess.run([sys.executable, "-c", WORKFLOW], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("checked"), out.stderr[-4000:]
