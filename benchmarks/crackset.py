"""Crack-set length of running cracks against the known path, beside the all-broken-bonds ``crack_length``.

Synthetic running cracks (straight, 30 deg, 45 deg, circular arc) from the left edge of a
1.5 x 1 dirichlet plate, faces opened and the tip carrying the mode III LEFM field with
``K = G rbar sqrt(2 pi zone)`` (process zone ~ ``zone * eps`` ahead of the tip), at m = 3 and
three resolutions; and simulated straight running cracks: copies of the default scene file
(``mode3_edge_crack``: 1 m plate, notch, irreversible bonds) at n x n nodes and m = 3, and
``mode_iii_edge_crack`` (2 x 1 plate) at a small size with reversible and irreversible bonds.
Per save the crack-set length is compared with its own tip's x (the crack runs from the left
edge), and with the far end of the last broken bond across the crack line (the saves while it
runs: from 2 spacings past the notch to 2 eps before the right collar).

    python -m benchmarks crackset [--resolutions 32 48 64] [--scene 64 96] [--edge 24] [--quick]

Prints the tables (markdown), writes ``benchmarks/results/crackset.json`` and ``crackset.png``.
``--quick``: the synthetic cracks at 16, 20, 24 nodes, no simulated run.
"""

from __future__ import annotations

import math
import pathlib
import time

import jax
import numpy as np

import peridax as pdx
from benchmarks import harness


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
            ahead = tip_ahead(case, cs.tips)  # the crack-set tip's offset along the path (+: past the exact tip)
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
                    "tip_ahead": ahead,
                    "crack_set_error_to_its_tip": cs.length / (exact + ahead) - 1.0,
                    "process_zone_area": cs.process_zone_area,
                    "process_zone_size": cs.process_zone_size.tolist(),
                    "spots_area": cs.spots_area,
                    "seconds": seconds,
                }
            )
    return rows


def tip_ahead(case, tips):
    """Offset (m) along the path's tangent at the exact tip of the crack-set tip nearest to it (0 without a tip)."""
    if not len(tips):
        return 0.0
    d = tips - np.asarray(case["tip"])
    nearest = d[np.argmin(np.hypot(*d.T))]
    return float(nearest @ np.array([math.cos(case["angle"]), math.sin(case["angle"])]))


def across_line_tip(model, u, g, row):
    """Tip (m) of a straight crack between node rows ``row - 1`` and ``row``: the far end of the last broken bond ``(0, 1)`` across it."""
    k = int(np.flatnonzero((model.offsets == (0, 1)).all(axis=1))[0])
    across = np.asarray(pdx.fracture.critical_bonds(model, u, collar=g))[k, :, row - 1]
    return model.grid.spacing * (int(np.flatnonzero(across).max()) + 1 if across.any() else 0)


def default_copy(n):
    """The default scene file at ``n x n`` nodes, m = 3 (same plate, notch, load, irreversible bonds): ``(model, sol, collar, irreversible)``."""
    over = (f"grid.shape=[{n},{n}]", f"material.horizon={3.0 / n!r}", "outputs.figures=false")
    setup = pdx.scene.load("mode3_edge_crack", over).build()
    sol = pdx.simulate(setup.model, setup.u0, setup.v0, **setup.simulate_kwargs())
    return setup.model, sol, setup.boundary_displacement, setup.irreversible


def edge_crack(n, irreversible):
    """``mode_iii_edge_crack(resolution=n)`` (2 x 1 plate, load 1.4), reversible or not."""
    model, u0, v0, run = pdx.experiments.mode_iii_edge_crack(resolution=n, irreversible=irreversible)
    return model, pdx.simulate(model, u0, v0, **run), run["boundary_displacement"], irreversible


def scene(name, n, make):
    """A simulated straight running crack: per save the crack set against its own tip and the across-line tip."""
    start = time.perf_counter()
    model, sol, collar, irreversible = make()
    jax.block_until_ready(sol.u)
    simulate_s = time.perf_counter() - start
    track = pdx.fracture.track_tips(model, sol.u, sol.t, collar=collar, irreversible=irreversible)
    xc, saves = model.collar_coordinates(), []
    for i, t in enumerate(np.asarray(sol.t)):
        g = collar(t, xc)
        tips = track["tips"][i, : track["tip_count"][i]]
        saves.append(
            {
                "t": float(t),
                "tip_x": float(tips[:, 0].max()) if len(tips) else None,
                "tip_track": across_line_tip(model, sol.u[i], g, n // 2),
                "crack_set": float(track["length"][i]),
                "crack_length": float(pdx.crack_length(model, sol.u[i], collar=g)),
                "tips": tips.tolist(),
                "speed": float(track["speed"][i]),
                "process_zone_area": float(track["process_zone_area"][i]),
            }
        )
    return model, sol, collar, {"summary": summary(name, n, irreversible, simulate_s, model, saves), "saves": saves}


def summary(name, n, irreversible, simulate_s, model, saves):
    """Errors of the crack-set length against its own tip's x (all saves after the first) and against the across-line tip (running saves)."""
    notch = saves[0]["tip_track"]
    far = model.grid.extent[0] - 2.0 * float(model.material.horizon)  # before the tip meets the right collar
    running = [s for s in saves if notch + 2.0 * model.grid.spacing < s["tip_track"] < far]
    err = lambda key: np.array([s[key] / s["tip_track"] - 1.0 for s in running])
    own = np.array([s["crack_set"] / s["tip_x"] - 1.0 for s in saves[1:] if s["tip_x"]])
    t_run = np.array([s["t"] for s in running])
    slope = lambda key: float(np.polyfit(t_run, [s[key] for s in running], 1)[0])
    return {
        "scene": name,
        "resolution": n,
        "irreversible": irreversible,
        "saves": len(saves),
        "running_saves": len(running),
        "simulate_s": simulate_s,
        "never_decreases": bool(np.all(np.diff([s["crack_set"] for s in saves]) >= 0)),
        "one_tip_saves": sum(len(s["tips"]) == 1 for s in saves[1:]),
        "own_tip_error_max": float(np.abs(own).max()),
        "crack_set_error_mean": float(np.mean(err("crack_set"))),
        "crack_set_error_min": float(err("crack_set").min()),
        "crack_set_error_max": float(err("crack_set").max()),
        "crack_length_error_mean": float(np.mean(err("crack_length"))),
        "crack_length_error_max": float(err("crack_length").max()),
        "speed_tip_track": slope("tip_track"),
        "speed_crack_set": slope("crack_set"),
        "speed_crack_length": slope("crack_length"),
    }


def figure(path, resolutions, zone, scene_parts):
    plt = harness.pyplot()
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
    harness.save_figure(fig, path, 110)


def markdown(rows, scenes):
    lines = [
        "| crack | n | exact (m) | crack set (m) | error | tip ahead (spacings) | error to its tip | crack_length (m) | error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['resolution']} | {r['exact']:.4f} | {r['crack_set']:.4f} | "
            f"{100 * r['crack_set_error']:+.2f}% | {r['tip_ahead'] / r['h']:+.2f} | {100 * r['crack_set_error_to_its_tip']:+.2f}% | "
            f"{r['crack_length']:.4f} | {100 * r['crack_length_error']:+.2f}% |"
        )
    if scenes:
        lines += [
            "",
            "| scene | n | bonds | never decreases | saves with one tip | crack set vs its tip: max | running saves | crack set vs across-line tip: mean [min, max] | crack_length: mean [max] | speed: tip track / crack set / crack_length (m/s) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for result in scenes:
            s = result["summary"]
            lines.append(
                f"| {s['scene']} | {s['resolution']} | {'irreversible' if s['irreversible'] else 'reversible'} | "
                f"{'yes' if s['never_decreases'] else 'no'} | {s['one_tip_saves']} of {s['saves'] - 1} | "
                f"{100 * s['own_tip_error_max']:.2f}% | {s['running_saves']} | {100 * s['crack_set_error_mean']:+.1f}% "
                f"[{100 * s['crack_set_error_min']:+.1f}%, {100 * s['crack_set_error_max']:+.1f}%] | "
                f"{100 * s['crack_length_error_mean']:+.1f}% [{100 * s['crack_length_error_max']:+.1f}%] | "
                f"{s['speed_tip_track']:.3f} / {s['speed_crack_set']:.3f} / {s['speed_crack_length']:.3f} |"
            )
    return "\n".join(lines)


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "crackset.json", quick="the synthetic cracks at 16, 20, 24 nodes, no simulated run")
    parser.add_argument("--resolutions", type=int, nargs=3, default=[32, 48, 64])
    parser.add_argument("--zone", type=float, default=1.0, help="process zone size over eps at the tip")
    parser.add_argument("--scene", type=int, nargs="*", default=[64, 96], help="copies of the default scene file, n x n nodes")
    parser.add_argument("--edge", type=int, default=24, help="mode_iii_edge_crack resolution, reversible and not (0: skip)")
    args = parser.parse_args(argv)
    if args.quick:
        args.resolutions, args.scene, args.edge = [16, 20, 24], [], 0
    rows = synthetic_rows(args.resolutions, args.zone)
    runs = [scene("default scene file", n, lambda n=n: default_copy(n)) for n in args.scene]
    if args.edge:
        for irreversible in (False, True):
            runs.append(scene("mode_iii_edge_crack", args.edge, lambda i=irreversible: edge_crack(args.edge, i)))
    print(markdown(rows, [r[3] for r in runs]))
    figure(
        pathlib.Path(args.out).with_suffix(".png"),
        args.resolutions,
        args.zone,
        runs[len(args.scene) - 1][:3] if args.scene else None,
    )
    out = {
        "note": "shared CPU, 2 cores for ~8 users: times are indicative only",
        "horizon_ratio": 3.0,
        "zone": args.zone,
        "box": BOX,
        "synthetic": rows,
        "scenes": [r[3] for r in runs],
    }
    return harness.write_json(args.out, out)


if __name__ == "__main__":
    main()
