"""Energy residual of an embedded scene's run with the alarm off: relative to the energy put in and to the former scale.

Relative to the energy put in is the library's ``Solution.energy_residual``; the former scale is
the largest energy present over the run. Prints the largest residual of each scale and the series;
each case is recorded in ``results/scene_residuals.json`` under ``"SCENE BITS [key=value ...]"``.

Usage: ``python -m benchmarks scene_residuals SCENE 64|32 [key=value ...]`` (float64 or float32; the
overrides as for ``peridax run --set``). ``--quick``: the standing wave on a 16^2 grid, 20 saves.
"""

from __future__ import annotations

from benchmarks import harness

QUICK = ("grid.shape=[16,16]", "material.horizon=0.1875", "time.duration=0.2", "outputs.saves=20", "outputs.figures=false")


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "scene_residuals.json", quick="the standing wave, 16^2, 20 saves")
    parser.add_argument("scene", nargs="?", help="an embedded scene's name or a scene file (required unless --quick)")
    parser.add_argument("bits", nargs="?", choices=("64", "32"), help="float64 or float32 (required unless --quick)")
    parser.add_argument("overrides", nargs="*", help="key=value, as for peridax run --set")
    args = parser.parse_args(argv)
    if args.quick and args.scene is None:
        args.scene, args.bits, args.overrides = "standing_wave", "64", list(QUICK)
    if args.scene is None or args.bits is None:
        parser.error("scene_residuals needs SCENE and BITS (64 or 32), e.g. `nucleation 64`; or --quick")
    with harness.precision(args.bits == "64"):
        case = residuals(args.scene, args.bits, tuple(args.overrides))
    return harness.record_case(args.out, " ".join([args.scene, args.bits, *args.overrides]), case)


def residuals(name: str, bits: str, overrides: tuple[str, ...]) -> dict:
    """Run scene ``name`` (``overrides`` applied) in ``float<bits>`` with the alarm off; its residuals on both scales."""
    import jax.numpy as jnp
    import numpy as np

    import peridax as pdx

    setup = pdx.scene.load(name, overrides).build()
    dtype = jnp.float64 if bits == "64" else jnp.float32
    kw = setup.simulate_kwargs() | {"max_energy_residual": None}
    sol = pdx.simulate(setup.model, jnp.asarray(setup.u0, dtype), jnp.asarray(setup.v0, dtype), **kw)
    balance = np.asarray(sol.total_energy - sol.total_energy[:1] + sol.load_work - sol.collar_work)
    present = np.abs(np.stack([sol.kinetic, sol.potential, sol.work, sol.load_work, sol.collar_work])).max()
    new, old = np.asarray(sol.energy_residual), balance / present
    print(f"{name} {sol.u.dtype}: max |u| {float(np.abs(sol.u).max()):.3g} m")
    print(
        f"  max |residual| {np.abs(new).max():.3g} at save {np.abs(new).argmax()} (energy put in); {np.abs(old).max():.3g} (former scale)"
    )
    print("  series", np.array2string(new, precision=3, max_line_width=200))
    return {
        "max_u": float(np.abs(sol.u).max()),
        "max_residual": float(np.abs(new).max()),
        "max_residual_former_scale": float(np.abs(old).max()),
        "residual": new.tolist(),
    }
