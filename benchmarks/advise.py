"""The advisor checked: each recommendation run at full size, its measured error and cost against the Pareto data.

Two scenes, three targets each, one ``peridax.limit.recommend`` call per target:

* the standing wave (``standing_wave`` at eps = 1/8, the horizon of the rows of
  ``benchmarks/results/pareto.json``): ``wave_speed`` 0.005 and 0.001, ``shear_modulus`` 0.001.
  The measured phase speed is ``arccos(a(t)) / t`` of the projection ``a(t) = <u(t), u0> / <u0, u0>``
  (``cos(W t)`` for the eigenmode), against the exact continuum solution's ``w = material.dispersion(|k|)``,
  its largest error over the saves with ``w t`` in (0.3, pi - 0.3). A Pareto row's wave-speed error is
  the one its L2 error at ``T = 1.17`` periods implies (``cos(W T) = cos(w T) +- e``, the larger of the two);
  its ``G_h / G`` that of its ``m`` and rule. The Pareto point is the cheapest row meeting the target, at
  the wall time stored in ``pareto.json`` (measured in that run, under another load than this one's).
* the mode III edge crack (``mode3_edge_crack``, a smaller copy: eps = 1/16, so m = 2, 3, 4 are
  32² to 64² nodes): ``crack_tip``, ``energy_release_rate``, ``energy_balance``. ``pareto.json``'s crack
  rows are another geometry (a 2:1 strip at load 1.4 U_c, eps changing with n), so the Pareto data here is
  this script's own sweep of every candidate (m x dt fraction, float32, the scene's rule), each run
  measured against a reference at m = 6 (96², dt = 0.3 stable, float32; m = 8 did not fit the shared machine's time): tip error = largest difference over time
  of the tip's distance from the notch's start, over the 0.7 m the crack can run.

Cost is the wall time of the compiled run (best of at least 5 calls and 0.2 s, after compilation), as in
``pareto.py`` (for the wave, of the run saving only its end, as there; the errors from a run saving every save); the recommended run must cost at most 2x its Pareto point. The machine is shared (about 8
users on 2 cores): times are noisy, and the JSON says so.

    python benchmarks/advise.py            # both scenes, < 15 min on the shared machine
"""

from __future__ import annotations

import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import harness  # noqa: E402
from harness import compiled  # noqa: E402
from pareto import PERIODS, timed  # noqa: E402

import peridax as pdx  # noqa: E402
from peridax.limit import _advise, _pilot  # noqa: E402

WAVE = ("material.horizon=0.125", "grid.shape=[16, 16]")
CRACK = ("material.horizon=0.0625", "grid.shape=[32, 32]")
WAVE_TARGETS = ({"wave_speed": 0.005}, {"wave_speed": 0.001}, {"shear_modulus": 0.001})
REFERENCE_M = 6
CRACK_TARGETS = ({"crack_tip": 0.35}, {"energy_release_rate": 0.05}, {"energy_balance": 2e-3})


def measure(setup, dtype: str, fraction: float | None = None, final_only: bool = False) -> dict:
    """Run ``setup`` (at ``fraction`` of the stable step if given) compiled once: solution, steps and wall time.

    ``final_only``: time the run that saves only its start and end, as ``pareto.py``'s standing wave does.
    """
    kw = setup.simulate_kwargs()
    if fraction is not None:
        per_save = max(1, math.ceil(kw["dt"] * kw["steps"] / (setup.saves * fraction * setup.stable_time_step)))
        kw.update(dt=kw["dt"] * kw["steps"] / (setup.saves * per_save), steps=setup.saves * per_save, save_every=per_save)
    if final_only:
        kw.update(save_every=kw["steps"])
    u0 = jnp.asarray(setup.u0, dtype)
    run = compiled(lambda a, b: pdx.simulate(setup.model, a, b, throw=False, **kw), u0, jnp.zeros_like(u0))[0]
    sol, wall = timed(run, u0, jnp.zeros_like(u0))
    return {"sol": sol, "steps": kw["steps"], "wall_s": wall}


def shear_error(setup) -> float:
    return abs(float(setup.model.shear_modulus / setup.model.material.shear_modulus) - 1)


def wave_errors(setup, sol) -> dict:
    u0 = np.asarray(setup.u0, np.float64)
    a = np.einsum("tij,ij->t", np.asarray(sol.u, np.float64), u0) / np.sum(u0 * u0)
    k = pdx.limit.wave_vector(setup.model.grid, (1, 1))
    w, t = float(setup.model.material.dispersion(jnp.linalg.norm(k))), np.asarray(sol.t)
    inside = (w * t > 0.3) & (w * t < math.pi - 0.3)
    speed = np.abs(np.arccos(np.clip(a[inside], -1, 1)) / t[inside] / w - 1)
    return {
        "wave_speed": float(speed.max()),
        "energy_balance": float(jnp.max(jnp.abs(sol.energy_residual))),
        "shear_modulus": shear_error(setup),
    }


def implied_speed_error(l2: float) -> float:
    """Wave-speed error a Pareto row's L2 error at T = PERIODS periods implies: ``cos(W T) = cos(w T) +- e``."""
    phi = 2 * math.pi * PERIODS
    turns = 2 * math.pi * math.floor(PERIODS)
    return max(abs((turns + math.acos(min(1.0, max(-1.0, math.cos(phi) + s * l2)))) / phi - 1) for s in (1, -1))


def row_of(c, predicted: dict, measured: dict, wall: float, target: dict, pareto: dict | None) -> dict:
    return {
        "target": target,
        "recommended": {
            "m": c.m,
            "grid": list(c.shape),
            "quadrature": c.quadrature,
            "dt_fraction": c.dt_fraction,
            "dtype": c.dtype,
        },
        "predicted_error": predicted,
        "predicted_s": c.seconds,
        "predicted_bytes": c.memory,
        "measured_error": measured,
        "measured_s": wall,
        "pareto_point": pareto,
        "meets_target": all(measured[k] <= v for k, v in target.items()),
        "cost_ratio": wall / pareto["wall_s"] if pareto else None,
    }


def wave_study(pareto_rows: list[dict]) -> dict:
    scene = pdx.scene.load("standing_wave", WAVE)
    rows, rate, pilots = [], None, []
    for target in WAVE_TARGETS:
        rec = _advise.recommend(scene, target, dtypes=("float32", "float64"), rate=rate)
        rate, pilots = rate or rec.rate, pilots + [p.__dict__ for p in rec.pilots]
        c = rec.best
        setup = pdx.scene.load("standing_wave", WAVE + c.overrides()).build()
        measured = wave_errors(setup, measure(setup, c.dtype)["sol"])
        run = measure(setup, c.dtype, final_only=True)  # the cost as pareto.py times it
        for r in pareto_rows:  # the scene's setups at every (m, rule) are built by now (cached)
            r["wave_speed"] = implied_speed_error(r["error"])
            r.setdefault("shear_modulus", shear_error(_advise._setup(scene, r["m"], r["quadrature"])))
        ((name, value),) = target.items()
        ok = [r for r in pareto_rows if r[name] <= value]
        best = min(ok, key=lambda r: r["wall_s"]) if ok else None
        point = {k: best[k] for k in ("eps", "m", "n", "quadrature", "dt_fraction", "dtype", "wall_s", name)} if best else None
        rows.append(row_of(c, c.errors, measured, run["wall_s"], target, point))
        print_row("wave", rows[-1])
    return {"scene": "standing_wave, " + ", ".join(WAVE), "rate": rate, "pilots": pilots, "rows": rows}


def crack_measures(setup, sol, ref_track, origin, length) -> dict:
    track = pdx.fracture.track_crack(setup.model, sol, origin=origin, collar=setup.boundary_displacement)
    dist = np.hypot(*(np.asarray(track["tip"], np.float64) - origin).T)
    t_ref, d_ref = ref_track
    tip = float(np.max(np.abs(np.interp(t_ref, np.asarray(track["t"]), dist) - d_ref))) / length
    gc = abs(float(setup.model.energy_release_rate / setup.model.material.energy_release_rate) - 1)
    return {"crack_tip": tip, "energy_release_rate": gc, "energy_balance": float(jnp.max(jnp.abs(sol.energy_residual)))}


def crack_study(ratios=(2, 3, 4), fractions=(0.9, 0.6, 0.3)) -> dict:
    scene = pdx.scene.load("mode3_edge_crack", CRACK)
    origin, length = _advise._run_length(scene)
    q = scene.data["quadrature"]
    ref_setup = _advise._setup(scene, REFERENCE_M, q)
    start = time.perf_counter()
    ref_sol = _pilot.run(ref_setup, 0.3, "float32")[0]  # one run: the reference needs no timing
    ref = {"wall_s": time.perf_counter() - start}
    track = pdx.fracture.track_crack(ref_setup.model, ref_sol, origin=origin, collar=ref_setup.boundary_displacement)
    ref_track = (np.asarray(track["t"]), np.hypot(*(np.asarray(track["tip"], np.float64) - origin).T))
    sweep = []
    for m in ratios:
        setup = _advise._setup(scene, m, q)
        for f in fractions:
            run = measure(setup, "float32", f)
            sweep.append(
                {
                    "m": m,
                    "dt_fraction": f,
                    "wall_s": run["wall_s"],
                    **crack_measures(setup, run["sol"], ref_track, origin, length),
                }
            )
            print(f"  crack sweep m={m} dt={f}: {sweep[-1]}", flush=True)
    rows, rate, pilots = [], None, []
    for target in CRACK_TARGETS:
        rec = _advise.recommend(
            scene, target, dtypes=("float32",), ratios=ratios, fractions=fractions, quadratures=(q,), rate=rate
        )
        rate, pilots = rate or rec.rate, pilots + [p.__dict__ for p in rec.pilots]
        c = rec.best
        mine = next(r for r in sweep if r["m"] == c.m and r["dt_fraction"] == c.dt_fraction)
        ((name, value),) = target.items()
        ok = [r for r in sweep if r[name] <= value]
        point = dict(min(ok, key=lambda r: r["wall_s"])) if ok else None
        measured = {k: mine[k] for k in ("crack_tip", "energy_release_rate", "energy_balance")}
        rows.append(row_of(c, c.errors, measured, mine["wall_s"], target, point))
        print_row("crack", rows[-1])
    ref_info = {
        "m": REFERENCE_M,
        "grid": list(ref_setup.model.grid.shape),
        "dt_fraction": 0.3,
        "dtype": "float32",
        "wall_s_with_compile": ref["wall_s"],
    }
    return {
        "scene": "mode3_edge_crack, " + ", ".join(CRACK),
        "reference": ref_info,
        "rate": rate,
        "pilots": pilots,
        "sweep": sweep,
        "rows": rows,
    }


def print_row(scene: str, r: dict) -> None:
    c, p = r["recommended"], r["pareto_point"]
    ((name, value),) = r["target"].items()
    print(
        f"{scene}: {name} <= {value:g}: m={c['m']} {c['grid']} {c['quadrature']} dt={c['dt_fraction']} {c['dtype']}: "
        f"predicted {r['predicted_error'][name]:.3g} in {r['predicted_s']:.3g} s, measured {r['measured_error'][name]:.3g} "
        f"in {r['measured_s']:.3g} s; Pareto point {p['wall_s'] if p else None} s -> ratio {r['cost_ratio']}",
        flush=True,
    )


def plot(out: dict, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, key, cloud in ((axes[0], "wave", out["pareto_wave"]), (axes[1], "crack", out["crack"]["sweep"])):
        rows = out[key]["rows"]
        names = sorted({n for r in rows for n in r["target"]})
        for name, colour in zip(names, plt.cm.tab10.colors):
            ax.scatter(
                [c["wall_s"] for c in cloud],
                [max(c[name], 1e-9) for c in cloud],
                s=10,
                color=colour,
                alpha=0.3,
                label=f"data: {name}",
            )
            for r in (r for r in rows if name in r["target"]):
                ax.axhline(r["target"][name], color=colour, lw=0.8, ls=":")
                ax.scatter(
                    r["measured_s"],
                    max(r["measured_error"][name], 1e-9),
                    marker="*",
                    s=160,
                    color=colour,
                    edgecolor="k",
                    label=f"recommended, measured: {name}",
                )
                ax.scatter(
                    r["measured_s"],
                    max(r["predicted_error"][name], 1e-9),
                    marker="_",
                    s=200,
                    color=colour,
                    label=f"predicted: {name}",
                )
                if r["pareto_point"]:
                    p = r["pareto_point"]
                    ax.scatter(
                        p["wall_s"],
                        max(p[name], 1e-9),
                        marker="o",
                        s=120,
                        facecolor="none",
                        edgecolor=colour,
                        label=f"Pareto point: {name}",
                    )
        ax.set(xscale="log", yscale="log", xlabel="wall time after compile (s)", ylabel="relative error", title=out[key]["scene"])
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "advise.json")
    parser.add_argument("--scenes", nargs="*", choices=("wave", "crack"), default=["wave", "crack"])
    args = parser.parse_args(argv)
    path = pathlib.Path(args.out)
    start = time.perf_counter()
    pareto_rows = harness.read_json(harness.RESULTS / "pareto.json")["rows"]
    out = harness.read_json(path) if path.exists() else {}
    out["note"] = (
        "shared machine (about 8 users on 2 cores, load average 10-16): wall times are noisy; the script is kept under 15 min"
    )
    if "wave" in args.scenes:
        out["wave"] = wave_study(pareto_rows)
        out["pareto_wave"] = [{k: r[k] for k in ("wall_s", "wave_speed", "shear_modulus")} for r in pareto_rows]
    if "crack" in args.scenes:
        out["crack"] = crack_study()
    out["script_s"] = time.perf_counter() - start
    out = harness.write_json(path, out)
    if "wave" in out and "crack" in out:
        plot(out, path.with_suffix(".png"))
    return out


if __name__ == "__main__":
    main()
