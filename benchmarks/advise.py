"""The advisor checked: each recommendation run at full size, its measured error and cost against the Pareto data.

Two scenes, three targets each, one ``peridax.advise.recommend`` call per target. Every time is the
best of interleaved calls of ``peridax.simulate`` (compiled once, the scene's own saves) in this run:
the recommended setting and its Pareto candidates take turns, so a burst of load falls on all of them.

* the standing wave at eps = 1/8 (the horizon of ``pareto.json``'s first rows), on a 4 x 4 tiled copy of
  the unit square (box 4 m, mode (4, 4): the same wave vector and spacing, so the same errors, with 16x
  the nodes, so that a run (64² to 192² nodes) times the computation, not the call): ``wave_speed`` 0.005
  and 0.001, ``shear_modulus`` 0.001. The measured phase speed is ``arccos(a(t)) / t`` of the projection
  ``a(t) = <u(t), u0> / <u0, u0>`` (``cos(W t)`` for the eigenmode), against the exact continuum
  ``w = material.dispersion(|k|)``, its largest error over the saves with ``w t`` in (0.3, pi - 0.3).
  The Pareto benchmark's configurations meeting a target are ``pareto.json``'s eps = 1/8 rows whose
  error meets it (a row's wave-speed error the one its L2 error at ``T = 1.17`` periods implies,
  ``cos(W T) = cos(w T) +- e``, the larger of the two; its ``G_h / G`` that of its ``m`` and rule); the
  two with the least work (nodes x offsets x steps) and the one fastest in ``pareto.json`` are run here
  at their settings on the same scene, and the Pareto point is the fastest of them in this run whose
  error measured here meets the target too (the scene's dt differs from ``pareto.py``'s).
* the mode III edge crack (``mode3_edge_crack``, a smaller copy: eps = 1/16, so m = 2, 3, 4 are
  32² to 64² nodes; dt fractions 0.9 and 0.3): ``crack_tip``, ``energy_release_rate``, ``energy_balance``.
  ``pareto.json``'s crack rows are another geometry (a 2:1 strip at load 1.4 U_c, eps changing with n),
  so the Pareto data is this script's own sweep of the 6 candidates (m x dt fraction, float32, the
  scene's rule), each measured against a reference at m = 6 (96², dt = 0.3 stable, float32: a finer one
  did not fit the script's 15 min): tip error = largest difference over time of the tip's distance
  from the notch's start, over the 0.7 m the crack can run. The advisor's pilots run first (their
  times are cold: compilation included); the sweep's runs at the pilots' settings reuse their compiled
  programs.

The machine may be shared with other jobs: the JSON records the load average at the start (its note) and the end.

    python -m benchmarks advise            # both scenes: 4 min on an idle 2-core machine, 13-19 min under load
"""

from __future__ import annotations

import math
import os
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness
from benchmarks.pareto import PERIODS

TILE = 4
WAVE = (
    "material.horizon=0.125",
    f"grid.size=[{TILE}.0, {TILE}.0]",
    f"initial.wave.modes=[{TILE}, {TILE}]",
    "grid.shape=[64, 64]",
)
WAVE_TARGETS = ({"wave_speed": 0.005}, {"wave_speed": 0.001}, {"shear_modulus": 0.001})
CRACK = ("material.horizon=0.0625", "grid.shape=[32, 32]")
CRACK_TARGETS = ({"crack_tip": 0.35}, {"energy_release_rate": 0.05}, {"energy_balance": 5e-3})
RATIOS, FRACTIONS, REFERENCE = (2, 3, 4, 6), (0.9, 0.3), (6, 0.3)  # the sweep: every m below the reference's


def setup_at(scene, m: int, quadrature: str):
    """The scene at ``h = horizon / m`` (the grid's box kept) with ``quadrature``, built (as the advisor builds its candidates)."""
    horizon = float((scene.data.get("material") or scene.data["calibration"])["horizon"])
    (lx, ly), n = scene.data["grid"]["size"], max(1, round(scene.data["grid"]["size"][0] * m / horizon))
    shape = (n, max(1, round(n * ly / lx)))
    data = {**scene.data, "quadrature": quadrature, "grid": {**scene.data["grid"], "shape": list(shape)}}
    if "quadrature" in data.get("material", {}):
        data.pop("quadrature")
    return pdx.scene.Scene.from_dict(data, f"{scene.source} at m = {m}").build()


def run_length(scene) -> tuple[np.ndarray, float]:
    """The notch's first point (tip tracking origin) and the distance from its tip to the box's edge along its last segment."""
    line = np.asarray(scene.data["notch"][0], np.float64)
    tip, d = line[-1], (line[-1] - line[-2]) / np.linalg.norm(line[-1] - line[-2])
    box = np.asarray(scene.data["grid"]["size"], np.float64)
    reach = [((box[i] if d[i] > 0 else 0.0) - tip[i]) / d[i] for i in range(2) if abs(d[i]) > 1e-12]
    return line[0], float(min(t for t in reach if t > 0))


def runner(setup, dtype: str, fraction: float | None = None):
    """A call of ``simulate`` on ``setup`` (at ``fraction`` of the stable step if given) that blocks; its first result and steps."""
    kw = setup.simulate_kwargs()
    if fraction is not None:
        per_save = max(1, math.ceil(kw["dt"] * kw["steps"] / (setup.saves * fraction * setup.stable_time_step)))
        kw.update(dt=kw["dt"] * kw["steps"] / (setup.saves * per_save), steps=setup.saves * per_save, save_every=per_save)
    u0 = jnp.asarray(setup.u0, dtype)

    def call():
        return jax.block_until_ready(pdx.simulate(setup.model, u0, jnp.zeros_like(u0), throw=False, **kw))

    return call, call(), kw["steps"]


def timings(calls: dict) -> dict:
    """Best wall time (s) of each call, interleaved, at least 5 rounds and 3 s."""
    return {k: v["wall_s"] for k, v in harness.interleaved(calls, seconds=3.0, min_rounds=5, warm_up=False).items()}


def shear_error(setup) -> float:
    return abs(float(setup.model.shear_modulus / setup.model.material.shear_modulus) - 1)


def wave_errors(setup, sol) -> dict:
    u0 = np.asarray(setup.u0, np.float64)
    a = np.einsum("tij,ij->t", np.asarray(sol.u, np.float64), u0) / np.sum(u0 * u0)
    k = pdx.limit.wave_vector(setup.model.grid, tuple(setup.scene.data["initial"]["wave"]["modes"]))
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


def cost_fields(costs: dict) -> dict:
    """The advisor's cost model per dtype (``peridax.advise._pilot.Cost``) as JSON: rate, and the call's and a save's cost."""
    return {"rate": {d: c.rate for d, c in costs.items()}, "cost": {d: c.__dict__ for d, c in costs.items()}}


def setting(c) -> dict:
    return {"m": c.m, "grid": list(c.shape), "quadrature": c.quadrature, "dt_fraction": c.dt_fraction, "dtype": c.dtype}


def row_of(c, measured: dict, wall: float, target: dict, pareto: dict | None) -> dict:
    return {
        "target": target,
        "recommended": setting(c),
        "predicted_error": c.errors,
        "predicted_s": c.seconds,
        "predicted_bytes": c.memory,
        "measured_error": measured,
        "measured_s": wall,
        "pareto_point": pareto,
        "meets_target": all(measured[k] <= v for k, v in target.items()),
        "cost_ratio": wall / pareto["wall_s"] if pareto else None,
    }


def pareto_candidates(rows: list[dict], name: str, value: float) -> list[dict]:
    """The Pareto benchmark's rows meeting ``name <= value``: the two of least work (nodes x offsets x steps) and the fastest stored."""
    ok = [r for r in rows if r[name] <= value]
    chosen = sorted(ok, key=lambda r: r["n"] ** 2 * r["K"] * r["steps"])[:2] + sorted(ok, key=lambda r: r["wall_s"])[:1]
    return list({(r["m"], r["quadrature"], r["dt_fraction"], r["dtype"]): r for r in chosen}.values())


def wave_study(pareto_rows: list[dict], targets=WAVE_TARGETS) -> dict:
    scene = pdx.scene.load("standing_wave", WAVE)
    horizon = float(scene.data["material"]["horizon"])
    pareto_rows = [r for r in pareto_rows if r["eps"] == horizon]
    for r in pareto_rows:  # the advisor builds the scene's setups at every (m, rule) too (cached)
        r["wave_speed"], r["shear_modulus"] = (
            implied_speed_error(r["error"]),
            shear_error(setup_at(scene, r["m"], r["quadrature"])),
        )
    runs: dict = {}  # (m, rule, dt fraction, dtype) -> {"call", "measured", "setup"}

    def run(m, q, f, dtype, shape):
        key = (m, q, f, dtype)
        if key not in runs:
            over = (f"grid.shape=[{shape[0]}, {shape[1]}]", f"quadrature={q}", f"time.dt_fraction={f:g}")
            setup = pdx.scene.load("standing_wave", WAVE + over).build()
            call, sol, steps = runner(setup, dtype)
            runs[key] = {"call": call, "steps": steps, "measured": wave_errors(setup, sol)}
        return key

    rows, rate, pilots = [], None, []
    for target in targets:
        rec = pdx.advise.recommend(scene, target, dtypes=("float32", "float64"), rate=rate)
        rate, pilots = rate or rec.cost, pilots + [p.__dict__ for p in rec.pilots]
        c, ((name, value),) = rec.best, target.items()
        mine = run(c.m, c.quadrature, c.dt_fraction, c.dtype, c.shape)
        points = pareto_candidates(pareto_rows, name, value)
        keys = [run(r["m"], r["quadrature"], r["dt_fraction"], r["dtype"], (r["n"] * TILE,) * 2) for r in points]
        walls = timings({k: runs[k]["call"] for k in {mine, *keys}})
        timed = [
            {
                **{k: r[k] for k in ("m", "quadrature", "dt_fraction", "dtype")},
                "grid": [r["n"] * TILE] * 2,
                f"pareto_json_{name}": r[name],
                "measured_error": runs[k]["measured"],
                "wall_s": walls[k],
            }
            for r, k in zip(points, keys)
        ]
        met = [p for p in timed if p["measured_error"][name] <= value]  # and meets it here, at the scene's dt
        best = min(met, key=lambda p: p["wall_s"]) if met else None
        rows.append({**row_of(c, runs[mine]["measured"], walls[mine], target, best), "pareto_timed": timed})
        print_row("wave", rows[-1])
    return {"scene": "standing_wave, " + ", ".join(WAVE), **cost_fields(rate), "pilots": pilots, "rows": rows}


def crack_measures(setup, sol, ref_track, origin, length) -> dict:
    track = pdx.experiments.track_crack(setup.model, sol, origin=origin, collar=setup.boundary_displacement)
    dist = np.hypot(*(np.asarray(track["tip"], np.float64) - origin).T)
    t_ref, d_ref = ref_track
    tip = float(np.max(np.abs(np.interp(t_ref, np.asarray(track["t"]), dist) - d_ref))) / length
    gc = abs(float(setup.model.energy_release_rate / setup.model.material.energy_release_rate) - 1)
    return {"crack_tip": tip, "energy_release_rate": gc, "energy_balance": float(jnp.max(jnp.abs(sol.energy_residual)))}


def crack_study() -> dict:
    scene = pdx.scene.load("mode3_edge_crack", CRACK)
    origin, length = run_length(scene)
    q = scene.data["quadrature"]
    recs, rate, pilots = [], None, []
    for target in CRACK_TARGETS:  # first: the pilots compile cold, as a user's would
        rec = pdx.advise.recommend(
            scene, target, dtypes=("float32",), ratios=RATIOS, fractions=FRACTIONS, quadratures=(q,), rate=rate
        )
        rate, pilots, recs = rate or rec.cost, pilots + [p.__dict__ for p in rec.pilots], recs + [rec]
    ref_setup = setup_at(scene, REFERENCE[0], q)
    start = time.perf_counter()
    ref_sol = runner(ref_setup, "float32", REFERENCE[1])[1]  # one run: the reference needs no timing
    ref_wall = time.perf_counter() - start
    track = pdx.experiments.track_crack(ref_setup.model, ref_sol, origin=origin, collar=ref_setup.boundary_displacement)
    ref_track = (np.asarray(track["t"]), np.hypot(*(np.asarray(track["tip"], np.float64) - origin).T))
    calls, sweep = {}, []
    for m in (m for m in RATIOS if m < REFERENCE[0]):
        setup = setup_at(scene, m, q)
        for f in FRACTIONS:
            calls[m, f], sol, steps = runner(setup, "float32", f)
            predicted = {
                n: c.errors[n] for rec in recs for c in rec.candidates if (c.m, c.dt_fraction) == (m, f) for n in c.errors
            }
            sweep.append(
                {
                    "m": m,
                    "dt_fraction": f,
                    "steps": steps,
                    **crack_measures(setup, sol, ref_track, origin, length),
                    "predicted": predicted,
                }
            )
    walls = timings(calls)
    for r in sweep:
        r["wall_s"] = walls[r["m"], r["dt_fraction"]]
        print(f"  crack sweep m={r['m']} dt={r['dt_fraction']}: {r}", flush=True)
    rows = []
    for target, rec in zip(CRACK_TARGETS, recs):
        c, ((name, value),) = rec.best, target.items()
        mine = next(r for r in sweep if r["m"] == c.m and r["dt_fraction"] == c.dt_fraction)
        ok = [r for r in sweep if r[name] <= value]
        point = {k: v for k, v in min(ok, key=lambda r: r["wall_s"]).items() if k != "predicted"} if ok else None
        measured = {k: mine[k] for k in ("crack_tip", "energy_release_rate", "energy_balance")}
        rows.append(row_of(c, measured, mine["wall_s"], target, point))
        print_row("crack", rows[-1])
    reference = {"m": REFERENCE[0], "grid": list(ref_setup.model.grid.shape), "dt_fraction": REFERENCE[1], "dtype": "float32"}
    reference["wall_s_with_compile"] = ref_wall
    reference["predicted_crack_tip_error"] = next(c.errors["crack_tip"] for c in recs[0].candidates if c.m == REFERENCE[0])
    return {
        "scene": "mode3_edge_crack, " + ", ".join(CRACK),
        "reference": reference,
        **cost_fields(rate),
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

    plt = harness.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    wave = [(p["wall_s"], p["measured_error"]) for r in out["wave"]["rows"] for p in r["pareto_timed"]]
    crack = [(r["wall_s"], r) for r in out["crack"]["sweep"]]
    for ax, key, cloud in ((axes[0], "wave", wave), (axes[1], "crack", crack)):
        rows = out[key]["rows"]
        for name, colour in zip(sorted({n for r in rows for n in r["target"]}), plt.cm.tab10.colors):
            ax.scatter(
                [w for w, _ in cloud],
                [max(e[name], 1e-9) for _, e in cloud],
                s=12,
                color=colour,
                alpha=0.3,
                label=f"timed here: {name}",
            )
            guess = [(w, e["predicted"][name]) for w, e in cloud if name in e.get("predicted", {})]  # the crack sweep's
            ax.scatter(
                [w for w, _ in guess],
                [g for _, g in guess],
                s=60,
                marker="_",
                color=colour,
                alpha=0.5,
                label=f"predicted, each: {name}",
            )
            for r in (r for r in rows if name in r["target"]):
                x = r["measured_s"]
                ax.axhline(r["target"][name], color=colour, lw=0.8, ls=":")
                ax.scatter(
                    x,
                    max(r["measured_error"][name], 1e-9),
                    marker="*",
                    s=160,
                    color=colour,
                    edgecolor="k",
                    label=f"recommended, measured: {name}",
                )
                ax.scatter(x, max(r["predicted_error"][name], 1e-9), marker="_", s=300, color=colour, label=f"predicted: {name}")
                if r["pareto_point"]:
                    p = r["pareto_point"]
                    ax.scatter(
                        p["wall_s"],
                        max(p.get("measured_error", p)[name], 1e-9),
                        marker="o",
                        s=120,
                        facecolor="none",
                        edgecolor=colour,
                        label=f"Pareto point: {name}",
                    )
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles))
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="wall time after compile, this run (s)",
            ylabel="relative error",
            title=out[key]["scene"],
        )
        ax.title.set_fontsize(8)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.legend(unique.values(), unique.keys(), fontsize=6)
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "advise.json", quick="the wave study's shear_modulus target alone")
    parser.add_argument("--scenes", nargs="*", choices=("wave", "crack"), default=["wave", "crack"])
    args = parser.parse_args(argv)
    if args.quick:
        args.scenes = ["wave"]
    with harness.precision(True):
        return studies(args)


def studies(args) -> dict:
    """The studies of ``args.scenes``, each written as it ends (the others in the file kept); the figure with both."""
    targets = WAVE_TARGETS[2:] if args.quick else WAVE_TARGETS
    path = pathlib.Path(args.out)
    start = time.perf_counter()
    out = harness.read_json(path) if path.exists() else {}
    out.pop("pareto_wave", None)
    load = os.getloadavg()[0]
    out["note"] = f"load average {load:.1f} at the start on {os.cpu_count()} cores; ratios are of calls interleaved in this run"
    for name, study in (("wave", wave_study), ("crack", crack_study)):
        if name in args.scenes:
            out[name] = study() if name == "crack" else study(harness.read_json(harness.RESULTS / "pareto.json")["rows"], targets)
            out["script_s"] = time.perf_counter() - start
            fresh = {k: v for k, v in out.items() if k not in ("machine", "command")}  # this run's machine and load
            out = harness.write_json(path, fresh)  # after each study: a failure later keeps it
    if "wave" in out and "crack" in out:
        plot(out, path.with_suffix(".png"))
    return out


if __name__ == "__main__":
    main()
