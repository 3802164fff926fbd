"""The energy alarm's reproducers: noise on an N^2 Dirichlet plate at r times the stable step, alarm off.

Usage: ``python benchmarks/alarm_reproducers.py N R STEPS SAVE_EVERY linear|nonlinear`` (float64):
noise of half the critical stretch over one spacing (``linear``) or u = 0.5 s_c in m (``nonlinear``,
the regime where 0.999 of the stable step blows up). Prints max |u| at the start and the end, the
largest |energy residual| (relative to the energy put in) and the first step past the default bound.
"""

import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import harness  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import peridax as pdx  # noqa: E402

RESULTS = os.path.join(os.path.dirname(__file__), "results", "alarm_reproducers.json")


def main():
    n, r, steps, every, regime = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / n)
    model = pdx.Model(mat, pdx.Grid((n, n), 1.0 / n))
    amplitude = 0.5 * float(mat.critical_stretch(1.0 / n)) * (1.0 / n if regime == "linear" else 1.0)
    u0 = amplitude * jax.random.uniform(jax.random.PRNGKey(0), (n, n), minval=-1, maxval=1)
    dt = r * float(model.stable_time_step())
    start = time.perf_counter()
    kw = dict(dt=dt, steps=steps, save_every=every, allow_unstable=r > 1, throw=False, max_energy_residual=None)
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), **kw)
    res, peak = np.asarray(sol.energy_residual), np.abs(np.asarray(sol.u)).max(axis=(1, 2))
    past = np.flatnonzero(~(np.abs(res) <= pdx.integrate.MAX_ENERGY_RESIDUAL))
    first = f"step {int(past[0]) * every}" if past.size else "never"
    wall = time.perf_counter() - start
    print(
        f"{n}^2, {r} x stable, {steps} steps, {regime}: max |u| {peak[0]:.3g} -> {peak[-1]:.3g} m, "
        f"max |residual| {np.nanmax(np.abs(res)):.3g}, past the default bound: {first} ({wall:.0f} s)"
    )
    case = {"max_u_start": float(peak[0]), "max_u_end": float(peak[-1]), "max_residual": float(np.nanmax(np.abs(res)))}
    case |= {"first_step_past_default_bound": int(past[0]) * every if past.size else None, "wall_s": wall}
    harness.record_case(RESULTS, " ".join(sys.argv[1:]), case)


if __name__ == "__main__":
    main()
