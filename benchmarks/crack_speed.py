"""Steady crack speed against load in a fixed-grip strip, with the energy accounting per unit crack advance.

A ``W x H`` strip (``H = 1`` m, ``W = 5`` m; ``G = 1`` Pa, ``rho = 1``, ``G_c = 0.01``
J/m^2, exponential potential, linear ``J``, m = 3) with an edge notch of 1 m along
``y = H/2`` and irreversible bonds; the collar holds ``+-U`` on the faces, ramped over
1 s and then held (``pdx.experiments.edge_crack_scene``). ``G0 = 2 G_h U^2 / H`` is the
release rate of the strip; ``G0 / G_c,h`` = the loads. The steady speed is the slope of
the tip position over the saves with the tip in ``[2, 4]`` m (1 m from the notch and from
the right end); the energies per unit advance over the same saves
(``pdx.fracture.steady_crack``). Orders of convergence and a Richardson limit from three
resolutions (nodes across ``H``). float32 throughout.

    python -m benchmarks crack_speed [--resolutions 32 48 64] [--loads 1.2 1.4 1.7 2 2.5 3] [--quick]

Writes ``benchmarks/results/crack_speed.json`` and ``crack_speed.png``.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time

import jax.numpy as jnp
import numpy as np
from scipy.optimize import brentq

import peridax as pdx
from benchmarks import harness

WIDTH, NOTCH, X_FROM, X_TO = 5.0, 1.0, 2.0, 4.0


def joined(parts: list) -> pdx.integrate.Solution:
    """One solution from consecutive chunks of ``simulate_chunks``: the time series joined, the rest from the last chunk."""
    n = parts[0].t.shape[0]
    out = {}
    for f in dataclasses.fields(pdx.integrate.Solution):
        values = [getattr(p, f.name) for p in parts]
        series = values[0] is not None and np.ndim(values[0]) > 0 and np.shape(values[0])[0] == n
        out[f.name] = jnp.concatenate(values) if series else values[-1]
    return pdx.integrate.Solution(**out)


def run(n: int, ratio: float, duration: float, saves: int) -> dict:
    """One strip run at ``n`` nodes across H and ``G0 / G_c,h = ratio``: the speed fit and energies per advance."""
    scene = pdx.experiments.edge_crack_scene(
        resolution=n,
        width=WIDTH,
        notch_length=NOTCH,
        load=math.sqrt(ratio),
        ramp_time=1.0,
        duration=duration,
        saves=saves,
        irreversible=True,
    )
    model, (u0, v0), kw = scene.model(), scene.initial(), scene.simulate_kwargs()
    chunks = pdx.integrate.simulate_chunks(
        model,
        u0,
        v0,
        dt=kw["dt"],
        chunks=kw["steps"] // kw["save_every"],
        steps_per_chunk=kw["save_every"],
        boundary_displacement=kw["boundary_displacement"],
        irreversible=True,
    )
    parts, history = [], []
    for sol in chunks:
        if not history:
            history.append(np.zeros(np.shape(sol.history), np.float32))
        parts.append(sol)
        history.append(np.asarray(sol.history))
    sol = joined(parts)
    G0 = 2.0 * float(model.shear_modulus) * (math.sqrt(ratio) * pdx.experiments.griffith_displacement(model)) ** 2
    c_s, G_ch = float(model.wave_speed), float(model.energy_release_rate)
    row = {
        "n": n,
        "load": ratio,
        "G0": G0,
        "G_ch": G_ch,
        "c_s": c_s,
        "energy_residual": float(np.max(np.abs(sol.energy_residual))),
    }
    try:
        steady = pdx.fracture.steady_crack(
            model, sol, history=np.stack(history), collar=kw["boundary_displacement"], line_y=0.5, x_from=X_FROM, x_to=X_TO
        )
    except ValueError as err:  # the tip never crossed the window: no steady run
        return {**row, "steady": False, "why": str(err)}
    fit, per = steady["fit"], steady["per_advance"]
    return {
        **row,
        "steady": True,
        "speed_over_cs": fit["speed"] / c_s,
        "fit_residual_m": fit["residual"],
        "t_window": fit["t_window"],
        "x_window": fit["x_window"],
        "window_saves": len(fit["saves"]),
        "per_advance_over_G0": {k: v / G0 for k, v in per.items()},
        "line_over_G_ch": per["line"] / G_ch,
        "tip": steady["tip"].tolist(),
        "t": steady["t"].tolist(),
    }


def order_and_limit(h, v):
    """Observed order ``p`` from three values at spacings ``h`` (decreasing) and the Richardson limit; ``None`` if not monotone."""
    d1, d2 = v[0] - v[1], v[1] - v[2]
    if d1 == 0 or d2 == 0 or d1 * d2 < 0:
        return None, None

    def gap(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - d1 / d2

    try:
        p = brentq(gap, 0.05, 12.0)
    except ValueError:
        return None, None
    return p, v[2] - d2 * h[2] ** p / (h[1] ** p - h[2] ** p)


def table(rows, resolutions, loads):
    out = []
    for ratio in loads:
        v = [next(r for r in rows if r["n"] == n and r["load"] == ratio) for n in resolutions]
        speeds = [r["speed_over_cs"] if r["steady"] else None for r in v]
        p, limit = (None, None)
        if all(s is not None for s in speeds):
            p, limit = order_and_limit([1.0 / n for n in resolutions], speeds)
        out.append({"load": ratio, "speed_over_cs": speeds, "order": p, "richardson": limit})
    return out


def figure(rows, summary, resolutions, path):
    plt = harness.pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for n in resolutions:
        pts = [(r["load"], r["speed_over_cs"]) for r in rows if r["n"] == n and r["steady"]]
        if pts:
            ax.plot(*zip(*pts), "o-", label=f"{n} nodes across H (eps/H = {3 / n:.3f})")
    lim = [(s["load"], s["richardson"]) for s in summary if s["richardson"] is not None]
    if lim:
        ax.plot(*zip(*lim), "k--", label="Richardson limit")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xlabel("G0 / G_c,h")
    ax.set_ylabel("steady speed v / c_s")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7)
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    ap = harness.parser(__doc__, "crack_speed.json", quick="n = 12, 16, 20 at G0/G_c,h = 2, 2 s, 8 saves")
    ap.add_argument("--resolutions", type=int, nargs=3, default=[32, 48, 64])
    ap.add_argument("--loads", type=float, nargs="+", default=[1.2, 1.4, 1.7, 2.0, 2.5, 3.0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--saves", type=int, default=40)
    args = ap.parse_args(argv)
    if args.quick:
        args.resolutions, args.loads, args.duration, args.saves = [12, 16, 20], [2.0], 2.0, 8
    rows, start = [], time.time()
    for n in args.resolutions:
        for ratio in args.loads:
            t0 = time.time()
            rows.append(run(n, ratio, args.duration, args.saves))
            r = rows[-1]
            print(
                f"n={n} G0/Gc={ratio}: v/c_s={r.get('speed_over_cs')} per_advance/G0={r.get('per_advance_over_G0')} ({time.time() - t0:.0f} s)",
                flush=True,
            )
    summary = table(rows, args.resolutions, args.loads)
    steady = [r for r in rows if r["steady"]]
    closure = [abs(r["per_advance_over_G0"]["sum"] - 1.0) for r in steady]
    line = [abs(r["line_over_G_ch"] - 1.0) for r in steady]
    out = {
        "note": "2 CPU cores shared with ~8 other jobs (timings are not comparable)",
        "dtype": "float32",
        "setup": {
            "width": WIDTH,
            "height": 1.0,
            "notch": NOTCH,
            "window_x": [X_FROM, X_TO],
            "horizon_ratio": 3,
            "ramp_time": 1.0,
            "G_c": 0.01,
        },
        "table": summary,
        "max_speed_over_cs": max((r["speed_over_cs"] for r in steady), default=None),
        "max_line_error": max(line, default=None),
        "max_closure_error": max(closure, default=None),
        "runs": rows,
        "seconds": time.time() - start,
    }
    out = harness.write_json(args.out, out)
    figure(rows, summary, args.resolutions, pathlib.Path(args.out).with_suffix(".png"))
    print("| G0/G_c,h | " + " | ".join(f"n={n}" for n in args.resolutions) + " | order | limit |")
    for s in summary:
        cells = " | ".join("-" if v is None else f"{v:.4f}" for v in s["speed_over_cs"])
        p = "-" if s["order"] is None else f"{s['order']:.2f}"
        lim = "-" if s["richardson"] is None else f"{s['richardson']:.4f}"
        print(f"| {s['load']} | {cells} | {p} | {lim} |")
    print(
        f"max v/c_s {out['max_speed_over_cs']}, line vs G_c,h max error {out['max_line_error']}, closure max error {out['max_closure_error']}"
    )
    return out


if __name__ == "__main__":
    main()
