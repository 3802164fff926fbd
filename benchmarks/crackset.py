"""Crack-set length of running cracks against the known path, beside the all-broken-bonds ``crack_length``.

Synthetic running cracks (straight, 30 deg, 45 deg, circular arc) from the left edge of a
1.5 x 1 dirichlet plate, faces opened and the tip carrying the mode III LEFM field with
``K = G rbar sqrt(2 pi zone)`` (process zone ~ ``zone * eps`` ahead of the tip), at m = 3 and
three resolutions; and the simulated default scene (``mode_iii_edge_crack``) at a small size,
where the reference tip is the far end of the last broken bond across the crack line (saves while
it runs: from 2 spacings past the notch to 2 eps before the right collar).

    PYTHONPATH=$PWD python benchmarks/crackset.py [--resolutions 32 48 64] [--scene 24]

Prints the tables (markdown), writes ``benchmarks/results/crackset.json`` and ``crackset.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import time

import jax
import numpy as np

import peridax as pdx


def _material(horizon):
    """G = 1 Pa, G_c = 0.01 J/m^2, rho = 1 kg/m^3: the continuum closed form of pdx.calibrate."""
    return pdx.calibrate(shear_modulus=1.0, energy_release_rate=0.01, horizon=horizon, density=1.0).material


BOX = (1.5, 1.0)
CASES = {
    "straight": {"tip": (1.0, 0.5), "angle": 0.0, "radius": None},
    "inclined 30 deg": {"tip": (1.0, 0.6), "angle": math.radians(30.0), "radius": None},
    "inclined 45 deg": {"tip": (0.9, 0.7), "angle": math.radians(45.0), "radius": None},
    "arc (radius 1 m)": {"tip": (1.1, 0.45), "angle": 0.0, "radius": 1.0},
}
RESULTS = pathlib.Path(__file__).parent / "results"


def plate(n: int) -> pdx.Model:
    h = 1.0 / n
    return pdx.Model(_material(3.0 * h), pdx.Grid((int(BOX[0] * n), n), h, boundary="dirichlet"))


def synthetic(model, case, zone):
    G = float(model.shear_modulus)
    K = G * float(model.material.potential.rbar) * math.sqrt(2.0 * math.pi * zone)
    kw = dict(case, stress_intensity=K, shear_modulus=G)
    u = pdx.fracture.mode_iii_crack_field(np.asarray(model.grid.coordinates()), **kw)
    return u, pdx.fracture.mode_iii_crack_field(np.asarray(model.collar_coordinates()), **kw)


def synthetic_rows(resolutions, zone):
    rows = []
    for name, case in CASES.items():
        exact = pdx.fracture.crack_path_length(BOX, **case)
        for n in resolutions:
            model = plate(n)
            u, g = synthetic(model, case, zone)
            start = time.perf_counter()
            cs = pdx.crack_set(model, u, collar=g)
            seconds = time.perf_counter() - start
            old = float(pdx.crack_length(model, u, collar=g))
            tip_error = float(np.min(np.hypot(*(cs.tips - np.asarray(case["tip"])).T))) if len(cs.tips) else None
            rows.append(
                {
                    "case": name,
                    "resolution": n,
                    "h": 1.0 / n,
                    "exact": exact,
                    "crack_set": cs.length,
                    "crack_set_error": cs.length / exact - 1.0,
                    "crack_length": old,
                    "crack_length_error": old / exact - 1.0,
                    "tips": cs.tips.tolist(),
                    "tip_error": tip_error,
                    "process_zone_area": cs.process_zone_area,
                    "process_zone_size": cs.process_zone_size.tolist(),
                    "spots_area": cs.spots_area,
                    "seconds": seconds,
                }
            )
    return rows


def across_line_tip(model, u, g, row):
    """Tip (m) of a straight crack between node rows ``row - 1`` and ``row``: the far end of the last broken bond ``(0, 1)`` across it."""
    k = int(np.flatnonzero((model.offsets == (0, 1)).all(axis=1))[0])
    across = np.asarray(pdx.fracture.critical_bonds(model, u, collar=g))[k, :, row - 1]
    return model.grid.spacing * (int(np.flatnonzero(across).max()) + 1 if across.any() else 0)


def scene(n):
    model, u0, v0, run = pdx.fracture.mode_iii_edge_crack(resolution=n)
    start = time.perf_counter()
    sol = pdx.simulate(model, u0, v0, **run)
    jax.block_until_ready(sol.u)
    simulate_s = time.perf_counter() - start
    collar = run["boundary_displacement"]
    track = pdx.fracture.track_tips(model, sol.u, sol.t, collar=collar)
    xc = model.collar_coordinates()
    saves = []
    for i, t in enumerate(np.asarray(sol.t)):
        g = collar(t, xc)
        saves.append(
            {
                "t": float(t),
                "tip_track": across_line_tip(model, sol.u[i], g, n // 2),
                "crack_set": float(track["length"][i]),
                "crack_length": float(pdx.crack_length(model, sol.u[i], collar=g)),
                "tips": track["tips"][i, : track["tip_count"][i]].tolist(),
                "speed": float(track["speed"][i]),
                "process_zone_area": float(track["process_zone_area"][i]),
            }
        )
    far = model.grid.extent[0] - 2.0 * float(model.material.horizon)  # before the tip meets the right collar
    running = [s for s in saves if 0.5 + 2.0 * model.grid.spacing < s["tip_track"] < far]
    err = lambda key: np.array([s[key] / s["tip_track"] - 1.0 for s in running])
    t_run = np.array([s["t"] for s in running])
    slope = lambda key: float(np.polyfit(t_run, [s[key] for s in running], 1)[0])
    summary = {
        "resolution": n,
        "saves": len(saves),
        "running_saves": len(running),
        "simulate_s": simulate_s,
        "crack_set_error_mean": float(np.mean(err("crack_set"))),
        "crack_set_error_min": float(err("crack_set").min()),
        "crack_set_error_max": float(err("crack_set").max()),
        "crack_length_error_mean": float(np.mean(err("crack_length"))),
        "crack_length_error_max": float(err("crack_length").max()),
        "speed_tip_track": slope("tip_track"),
        "speed_crack_set": slope("crack_set"),
        "speed_crack_length": slope("crack_length"),
    }
    return model, sol, collar, {"summary": summary, "saves": saves}


def figure(path, resolutions, zone, scene_parts):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    model = plate(resolutions[1])
    case = CASES["arc (radius 1 m)"]
    u, g = synthetic(model, case, zone)
    panels = [(axes[0], model, u, g, f"arc crack, LEFM tip field, n = {resolutions[1]}")]
    if scene_parts is not None:
        m2, sol, collar = scene_parts
        panels.append(
            (
                axes[1],
                m2,
                np.asarray(sol.u[-1]),
                collar(sol.t[-1], m2.collar_coordinates()),
                f"default scene at t = {float(sol.t[-1]):.2f} s",
            )
        )
    for ax, m, uu, gg, title in panels:
        cs = pdx.crack_set(m, uu, collar=gg)
        x = np.asarray(m.grid.coordinates())
        ax.pcolormesh(x[..., 0], x[..., 1], uu, shading="nearest", cmap="RdBu_r")
        for seg in cs.segments():
            ax.plot(seg[:, 0], seg[:, 1], "k-", lw=1.2)
        pz = x[cs.process_zone]
        ax.plot(pz[:, 0], pz[:, 1], ".", color="orange", ms=3, label="process zone")
        if len(cs.spots.nonzero()[0]):
            sp = x[cs.spots]
            ax.plot(sp[:, 0], sp[:, 1], ".", color="grey", ms=2, label="damage spots")
        ax.plot(cs.tips[:, 0], cs.tips[:, 1], "g*", ms=12, label="tips")
        ax.set_title(title + " (crack set: black)")
        ax.set_aspect("equal")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def markdown(rows, scene_result):
    lines = ["| crack | n | exact (m) | crack set (m) | error | crack_length (m) | error |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['resolution']} | {r['exact']:.4f} | {r['crack_set']:.4f} | "
            f"{100 * r['crack_set_error']:+.2f}% | {r['crack_length']:.4f} | {100 * r['crack_length_error']:+.2f}% |"
        )
    if scene_result is not None:
        s = scene_result["summary"]
        lines += [
            "",
            "| default scene n | running saves | crack set error mean [min, max] | crack_length error mean [max] | speed: tip track / crack set / crack_length (m/s) |",
            "|---|---|---|---|---|",
            (
                f"| {s['resolution']} | {s['running_saves']} | {100 * s['crack_set_error_mean']:+.1f}% "
                f"[{100 * s['crack_set_error_min']:+.1f}%, {100 * s['crack_set_error_max']:+.1f}%] | "
                f"{100 * s['crack_length_error_mean']:+.1f}% [{100 * s['crack_length_error_max']:+.1f}%] | "
                f"{s['speed_tip_track']:.3f} / {s['speed_crack_set']:.3f} / {s['speed_crack_length']:.3f} |"
            ),
        ]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", type=int, nargs=3, default=[32, 48, 64])
    parser.add_argument("--zone", type=float, default=1.0, help="process zone size over eps at the tip")
    parser.add_argument("--scene", type=int, default=24, help="default scene resolution (0: skip)")
    args = parser.parse_args()
    rows = synthetic_rows(args.resolutions, args.zone)
    scene_parts, scene_result = None, None
    if args.scene:
        m2, sol, collar, scene_result = scene(args.scene)
        scene_parts = (m2, sol, collar)
    print(markdown(rows, scene_result))
    RESULTS.mkdir(exist_ok=True)
    figure(RESULTS / "crackset.png", args.resolutions, args.zone, scene_parts)
    out = {
        "machine": "shared CPU, 2 cores for ~8 users: times are indicative only",
        "horizon_ratio": 3.0,
        "zone": args.zone,
        "box": BOX,
        "synthetic": rows,
        "scene": scene_result,
        "command": "PYTHONPATH=$PWD python benchmarks/crackset.py",
    }
    (RESULTS / "crackset.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
