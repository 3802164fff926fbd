"""The speed-accuracy trade: error against wall time over the knobs a user picks.

Scene (docs/physics.md §4): a small standing wave ``u0 = A sin(2 pi x) sin(2 pi y)``, ``v0 = 0``
on the periodic unit square, whose exact continuum-peridynamic solution is
``cos(w t) u0`` with ``w = material.dispersion(|k|)`` at the material's horizon. Each
configuration (horizon ``eps``, ``m = eps / h``, quadrature rule, ``dt / stable_time_step()``,
precision) runs ``simulate`` to ``T = 1.17`` periods; the error is the relative L2
error of ``u(T)``, the cost its wall time after compilation (compile time and XLA
memory recorded too). The script marks the Pareto front (no configuration both
faster and more accurate), draws error against time (log-log) to
``benchmarks/results/pareto.png`` and prints, per target accuracy, the cheapest
configuration that reaches it. Every quadrature rule the library offers is swept:
the plain rules and their discretely calibrated (``G_h = G``) compatible twins.

Second scene, the mode III edge crack (``peridax.experiments.mode_iii_edge_crack``, irreversible bonds,
load 1.4 ``U_c``): resolution ``n`` (nodes across the height), ``m``, ``dt / stable_time_step()``
and precision are swept, and each run is compared with a converged reference (the finest
``n`` at ``m = 3``, ``dt = 0.4`` stable, float64): the tip error is the largest difference of
the crack tip's ``x`` over time (interpolated to the reference's save times), over the length
the crack can run; the energy error the largest difference of the strain energy over time,
over its maximum. Results under ``"crack"`` in the JSON and in ``pareto_crack.png``.

    python -m benchmarks pareto                  # both scenes, ~10 min on 2 idle cores
    python -m benchmarks pareto --scenes crack   # the crack scene only
    python -m benchmarks pareto --quick          # the wave at eps = 1/4, m = 2, both rules' float64 rows, dt 0.9
"""

from __future__ import annotations

import itertools
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness
from benchmarks.harness import compiled, interleaved  # compiles with peridax.compiler_options(); XLA's memory estimate
from benchmarks.quadrature import QUADRATURES

AMPLITUDE, PERIODS = 1e-3, 1.17
TARGETS = (1e-1, 1e-2, 1e-3)


def run(eps: float, m: int, quadrature: str, fraction: float, dtype) -> dict:
    n = int(round(m / eps))
    h = 1.0 / n
    material = pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=m * h)
    model = pdx.Model(material, pdx.Grid((n, n), h, "periodic"), quadrature=quadrature)
    x = (np.arange(n) + 0.5) * h
    u0 = AMPLITUDE * np.sin(2 * np.pi * x)[:, None] * np.sin(2 * np.pi * x)[None, :]
    k = 2 * math.pi * math.sqrt(2.0)
    omega = float(material.dispersion(k))
    T = PERIODS * 2 * math.pi / omega
    steps = int(math.ceil(T / (fraction * float(model.stable_time_step()))))
    dt = T / steps
    u0j = jnp.asarray(u0, dtype)

    def final(u):  # dt is below the stable step by construction
        return pdx.simulate(model, u, jnp.zeros_like(u), dt=dt, steps=steps, save_every=steps, allow_unstable=True).u[-1]

    executable, compile_s, memory = compiled(final, u0j)
    u, wall = timed(executable, u0j)
    exact = math.cos(omega * T) * u0
    error = float(np.linalg.norm(np.asarray(u, np.float64) - exact) / np.linalg.norm(u0))
    return {
        "eps": eps,
        "m": m,
        "n": n,
        "quadrature": quadrature,
        "dt_fraction": fraction,
        "dtype": np.dtype(dtype).name,
        "steps": steps,
        "K": len(model.offsets),
        "wall_s": wall,
        "compile_s": compile_s,
        "xla_bytes": memory,
        "error": error,
    }


def timed(executable, *args):
    """The result (its call is the warm-up) and the best wall time of at least 5 more calls and 0.2 s."""
    out = jax.block_until_ready(executable(*args))
    return out, interleaved({"run": lambda: jax.block_until_ready(executable(*args))}, seconds=0.2, min_rounds=5, warm_up=False)[
        "run"
    ]["wall_s"]


def pareto_front(rows: list[dict], error: str = "error", flag: str = "on_front") -> None:
    """Mark ``flag``: no other row is at least as fast and at least as accurate in ``error``, and better in one."""
    for r in rows:
        r[flag] = not any(
            (o["wall_s"] <= r["wall_s"] and o[error] <= r[error]) and (o["wall_s"] < r["wall_s"] or o[error] < r[error])
            for o in rows
        )


def recommend(rows: list[dict]) -> dict:
    best = {}
    for target in TARGETS:
        ok = [r for r in rows if r["error"] <= target]
        if ok:
            r = min(ok, key=lambda r: r["wall_s"])
            best[f"{target:g}"] = {k: r[k] for k in ("eps", "m", "n", "quadrature", "dt_fraction", "dtype", "error", "wall_s")}
    return best


def plot(rows: list[dict], path: pathlib.Path) -> None:
    plt = harness.pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    markers = {q: mk for q, mk in zip(sorted({r["quadrature"] for r in rows}), "osD^v")}
    for (q, dt), colour in zip(itertools.product(sorted(markers), ("float32", "float64")), plt.cm.tab10.colors):
        sel = [r for r in rows if r["quadrature"] == q and r["dtype"] == dt]
        ax.scatter(
            [r["wall_s"] for r in sel], [r["error"] for r in sel], marker=markers[q], color=colour, alpha=0.6, label=f"{q}, {dt}"
        )
    front = sorted((r for r in rows if r["on_front"]), key=lambda r: r["wall_s"])
    ax.plot([r["wall_s"] for r in front], [r["error"] for r in front], "k-", lw=1.5, label="Pareto front")
    for r in front:
        ax.annotate(f"eps={r['eps']:g} m={r['m']} dt={r['dt_fraction']}", (r["wall_s"], r["error"]), fontsize=6)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="wall time after compile (s)",
        ylabel="relative L2 error of u(T)",
        title="Standing wave, continuum PD exact solution: error vs cost",
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    harness.save_figure(fig, path)


def crack_run(n: int, m: int, courant: float, dtype) -> dict:
    """One mode III run: wall time after compile, and the tip and strain energy against time."""
    model, u0, v0, run = pdx.experiments.mode_iii_edge_crack(
        resolution=n, horizon_ratio=m, courant=courant, irreversible=True, load=1.4
    )
    u0, v0 = jnp.asarray(u0, dtype), jnp.asarray(v0, dtype)

    executable, compile_s, memory = compiled(lambda a, b: pdx.simulate(model, a, b, allow_unstable=True, **run), u0, v0)
    sol, wall = timed(executable, u0, v0)
    track = pdx.experiments.track_crack(model, sol, origin=(0.0, 0.5), collar=run["boundary_displacement"])
    return {
        "n": n,
        "m": m,
        "dt_fraction": courant,
        "dtype": np.dtype(dtype).name,
        "grid": list(model.grid.shape),
        "steps": run["steps"],
        "K": len(model.offsets),
        "wall_s": wall,
        "compile_s": compile_s,
        "xla_bytes": memory,
        "t": np.asarray(track["t"]).tolist(),
        "tip_x": np.asarray(track["tip"][:, 0], np.float64).tolist(),
        "strain_energy": np.asarray(sol.potential, np.float64).tolist(),
    }


def crack_errors(row: dict, ref: dict, run_length: float) -> None:
    t = np.asarray(ref["t"])
    t = t[t <= row["t"][-1]]
    tip = np.interp(t, row["t"], row["tip_x"]) - np.interp(t, ref["t"], ref["tip_x"])
    energy = np.interp(t, row["t"], row["strain_energy"]) - np.interp(t, ref["t"], ref["strain_energy"])
    row["tip_error"] = float(np.abs(tip).max() / run_length)
    row["energy_error"] = float(np.abs(energy).max() / np.abs(ref["strain_energy"]).max())


def crack_study(resolutions, ratios, fractions, reference_n) -> dict:
    print(f"mode III crack: reference n = {reference_n}, m = 3, dt = 0.4 stable, float64")
    ref = crack_run(reference_n, 3, 0.4, np.float64)
    rows = []
    print(
        f"{'n':>4} {'m':>2} {'dt/dt_s':>7} {'dtype':>8} | {'tip err':>8} {'energy err':>10} {'wall s':>7} {'compile s':>9} {'XLA MB':>6}"
    )
    for n, m, fr, dt in itertools.product(resolutions, ratios, fractions, (np.float32, np.float64)):
        r = crack_run(n, m, fr, dt)
        crack_errors(r, ref, 2.0 - 0.5)
        rows.append(r)
        print(
            f"{n:4d} {m:2d} {fr:7.2f} {r['dtype']:>8} | {r['tip_error']:8.2e} {r['energy_error']:10.2e} {r['wall_s']:7.3f} {r['compile_s']:9.2f} {(r['xla_bytes'] or 0) / 2**20:6.1f}",
            flush=True,
        )
    pareto_front(rows, "tip_error")
    pareto_front(rows, "energy_error", "on_energy_front")
    best = {}
    for target in (0.1, 0.03, 0.01):
        ok = [r for r in rows if r["tip_error"] <= target and r["energy_error"] <= target]
        if ok:
            r = min(ok, key=lambda r: r["wall_s"])
            best[f"{target:g}"] = {k: r[k] for k in ("n", "m", "dt_fraction", "dtype", "tip_error", "energy_error", "wall_s")}
    return {
        "reference": {k: ref[k] for k in ("n", "m", "dt_fraction", "dtype", "grid", "steps", "wall_s", "compile_s")},
        "rows": rows,
        "recommendations": best,
    }


def plot_crack(study: dict, path: pathlib.Path) -> None:
    plt = harness.pyplot()
    rows = study["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, front in ((axes[0], "tip_error", "on_front"), (axes[1], "energy_error", "on_energy_front")):
        for (m, dt), colour in zip(
            itertools.product(sorted({r["m"] for r in rows}), ("float32", "float64")), plt.cm.tab10.colors
        ):
            sel = [r for r in rows if r["m"] == m and r["dtype"] == dt]
            ax.scatter(
                [r["wall_s"] for r in sel], [max(r[key], 1e-6) for r in sel], color=colour, alpha=0.7, label=f"m={m}, {dt}"
            )
        line = sorted((r for r in rows if r[front]), key=lambda r: r["wall_s"])
        ax.plot([r["wall_s"] for r in line], [max(r[key], 1e-6) for r in line], "k-", lw=1.5, label="Pareto front")
        for r in line:
            ax.annotate(f"n={r['n']} m={r['m']} dt={r['dt_fraction']}", (r["wall_s"], max(r[key], 1e-6)), fontsize=6)
        ax.set(xscale="log", yscale="log", xlabel="wall time after compile (s)", ylabel=key.replace("_", " "))
        ax.legend(fontsize=7)
    fig.suptitle(f"Mode III edge crack (irreversible), against n = {study['reference']['n']}, m = 3: error vs cost")
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "pareto.json", quick="the wave at eps = 1/4, m = 2, dt 0.9 (every rule, both precisions)")
    parser.add_argument("--scenes", nargs="*", choices=("wave", "crack"), default=["wave", "crack"])
    parser.add_argument("--horizons", type=float, nargs="*", default=[1 / 8, 1 / 16])
    parser.add_argument("--ratios", type=int, nargs="*", default=[2, 3, 4, 6])
    parser.add_argument("--fractions", type=float, nargs="*", default=[0.9, 0.3])
    parser.add_argument("--crack-resolutions", type=int, nargs="*", default=[16, 24, 32, 48])
    parser.add_argument("--crack-ratios", type=int, nargs="*", default=[2, 3, 4])
    parser.add_argument("--crack-fractions", type=float, nargs="*", default=[0.8, 0.4])
    parser.add_argument("--crack-reference", type=int, default=96)
    args = parser.parse_args(argv)
    if args.quick:
        args.scenes, args.horizons, args.ratios, args.fractions = ["wave"], [1 / 4], [2], [0.9]
    with harness.precision(True):
        return studies(args)


def studies(args) -> dict:
    """The scenes of ``args``, each written as it ends (the other's results in the file kept), and their figures."""
    path = pathlib.Path(args.out)
    out = harness.read_json(path) if path.exists() else {}
    if "crack" in args.scenes:
        out["crack"] = crack_study(args.crack_resolutions, args.crack_ratios, args.crack_fractions, args.crack_reference)
        out = harness.write_json(path, out)
        plot_crack(out["crack"], path.with_name("pareto_crack.png"))
        for target, r in out["crack"]["recommendations"].items():
            print(
                f"crack, tip and energy error <= {target}: n={r['n']}, m={r['m']}, dt = {r['dt_fraction']} stable, {r['dtype']}"
                f" -> tip {r['tip_error']:.2e}, energy {r['energy_error']:.2e} in {r['wall_s']:.3f} s"
            )
    if "wave" in args.scenes:
        out.update(wave_study(args))
        out = harness.write_json(path, out)
        plot(out["rows"], path.with_suffix(".png"))
    return out


def wave_study(args) -> dict:
    rows = []
    print(
        f"{'eps':>7} {'m':>2} {'n':>4} {'quadrature':>24} {'dt/dt_s':>7} {'dtype':>8} | {'error':>9} {'wall s':>7} {'compile s':>9} {'XLA MB':>6}"
    )
    for eps, m, q, fr, dt in itertools.product(args.horizons, args.ratios, QUADRATURES, args.fractions, (np.float32, np.float64)):
        r = run(eps, m, q, fr, dt)
        rows.append(r)
        print(
            f"{eps:7.4f} {m:2d} {r['n']:4d} {q:>24} {fr:7.2f} {r['dtype']:>8} | {r['error']:9.2e} {r['wall_s']:7.3f} {r['compile_s']:9.2f} {(r['xla_bytes'] or 0) / 2**20:6.1f}",
            flush=True,
        )
    pareto_front(rows)
    out = {"scene": {"amplitude": AMPLITUDE, "periods": PERIODS, "k": [1, 1]}, "rows": rows, "recommendations": recommend(rows)}
    print("Pareto front:")
    for r in sorted((r for r in rows if r["on_front"]), key=lambda r: r["wall_s"]):
        print(
            f"  error {r['error']:.2e} in {r['wall_s']:.3f} s: eps={r['eps']:g} m={r['m']} {r['quadrature']} dt={r['dt_fraction']} {r['dtype']}"
        )
    for target, r in out["recommendations"].items():
        print(
            f"for error <= {target}: eps={r['eps']:g}, m={r['m']} (n={r['n']}), {r['quadrature']}, dt = {r['dt_fraction']} stable, {r['dtype']}"
            f" -> {r['error']:.2e} in {r['wall_s']:.3f} s"
        )
    return out


if __name__ == "__main__":
    main()
