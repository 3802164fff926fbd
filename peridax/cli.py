"""The ``peridax`` command: a short demonstration run of the default material."""

from __future__ import annotations

import argparse
import time

import jax.numpy as jnp

from . import Exponential, Grid, Linear, Material, Model, simulate


def demo(n: int = 64, steps: int = 400) -> None:
    """Print the constants of a small periodic model and the energy balance of a short run."""
    material = Material(potential=Exponential(fp0=1.0, finf=0.05), influence=Linear(), horizon=3.0 / n, density=1.0)
    model = Model(material, Grid(shape=(n, n), spacing=1.0 / n, boundary="periodic"))
    dt = 0.5 * model.stable_time_step()
    x = model.grid.coordinates()
    u0 = 1e-3 * jnp.sin(2 * jnp.pi * x[..., 0]) * jnp.sin(4 * jnp.pi * x[..., 1])
    print(f"shear modulus        G   = {float(material.shear_modulus):.6g} Pa  (discrete G_h = {float(model.shear_modulus):.6g})")
    print(f"wave speed           c_s = {float(material.wave_speed):.6g} m/s")
    print(f"energy release rate  G_c = {float(material.energy_release_rate):.6g} J/m^2  (discrete {float(model.energy_release_rate):.6g})")
    print(f"stable time step     dt  = {float(model.stable_time_step()):.6g} s  (running at 0.5x)")
    start = time.perf_counter()
    sol = simulate(model, u0, jnp.zeros_like(u0), dt=dt, steps=steps, save_every=steps // 4)
    sol.u.block_until_ready()
    wall = time.perf_counter() - start
    print(f"{steps} steps on a {n}x{n} grid in {wall:.2f} s (compile included)")
    for t, e, r in zip(sol.t, sol.total_energy, sol.energy_residual):
        print(f"  t = {float(t):9.4f} s   E = {float(e):.10e} J   residual = {float(r):+.2e}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="peridax", description=__doc__)
    parser.add_argument("--n", type=int, default=64, help="nodes per side of the demonstration grid")
    parser.add_argument("--steps", type=int, default=400, help="number of time steps")
    args = parser.parse_args(argv)
    demo(args.n, args.steps)
