"""Energy residual of an embedded scene's run with the alarm off: relative to the energy put in (the
library's ``Solution.energy_residual``) and to the former scale (the largest energy present over the run).

Usage: ``python benchmarks/scene_residuals.py SCENE 64|32 [key=value ...]`` (float64 or float32; the
overrides as for ``peridax run --set``). Prints the largest residual of each scale and the series.
"""

import os
import sys

import jax

jax.config.update("jax_enable_x64", sys.argv[2] == "64")
import harness  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import peridax as pdx  # noqa: E402
from peridax import scene  # noqa: E402

RESULTS = os.path.join(os.path.dirname(__file__), "results", "scene_residuals.json")


def main():
    setup = scene.load(sys.argv[1], tuple(sys.argv[3:])).build()
    dtype = jnp.float64 if sys.argv[2] == "64" else jnp.float32
    kw = setup.simulate_kwargs() | {"max_energy_residual": None}
    sol = pdx.simulate(setup.model, jnp.asarray(setup.u0, dtype), jnp.asarray(setup.v0, dtype), **kw)
    balance = np.asarray(sol.total_energy - sol.total_energy[:1] + sol.load_work - sol.collar_work)
    present = np.abs(np.stack([sol.kinetic, sol.potential, sol.work, sol.load_work, sol.collar_work])).max()
    new, old = np.asarray(sol.energy_residual), balance / present
    print(f"{sys.argv[1]} {sol.u.dtype}: max |u| {float(np.abs(sol.u).max()):.3g} m")
    print(
        f"  max |residual| {np.abs(new).max():.3g} at save {np.abs(new).argmax()} (energy put in); {np.abs(old).max():.3g} (former scale)"
    )
    print("  series", np.array2string(new, precision=3, max_line_width=200))
    case = {
        "max_u": float(np.abs(sol.u).max()),
        "max_residual": float(np.abs(new).max()),
        "max_residual_former_scale": float(np.abs(old).max()),
    }
    harness.record_case(RESULTS, " ".join(sys.argv[1:]), case | {"residual": new.tolist()})


if __name__ == "__main__":
    main()
