"""Griffith threshold of the discrete fixed-grip strip, and the simulated onset of the notched strip that brackets it.

1. ``pdx.fracture.strip_threshold`` at m = 3 over eps/H (both quadratures): ``U_c,h``, the
   release rate ``G0,h = 2 G_h U_c,h^2 / H`` against ``G_c,h`` (-> 1 at first order) and the
   continuum ``G0 = 2 G U_c,h^2 / H`` against ``G_c``.
2. The notched strip (``pdx.fracture.notched_strip``: H = 1, length 4, notch to x = 1,
   irreversible bonds, the collar ramped smoothly over 9.5 s to ``load * U_c,h`` and held) at
   loads 0.99 and 1.01 and two resolutions: the crack set's tip (``pdx.crack_set``) per save.

Run:  python -m benchmarks strip [--quick]
Writes benchmarks/results/strip.json and benchmarks/results/strip.png.
"""

from __future__ import annotations

import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness

M = 3
LENGTH, NOTCH, RAMP = 4.0, 1.0, 9.5  # m, m, s


def material(n: int, m: int = M) -> pdx.Material:
    """The scaled material (G = 1 Pa, c_s = 1 m/s, G_c = 0.01 J/m^2) at eps = m / n (H = 1 m)."""
    return pdx.calibrate(
        shear_modulus=1.0, wave_speed=1.0, energy_release_rate=0.01, horizon=m / n, potential="exponential", influence="linear"
    ).material


def threshold_table(resolutions, quadrature: str) -> list[dict]:
    """``strip_threshold`` over ``n`` nodes across H = 1 at m = 3, with the observed order of ``G0,h / G_c,h - 1``."""
    rows = []
    for n in resolutions:
        r = pdx.fracture.strip_threshold(pdx.Model(material(n), pdx.Grid((8, n), 1.0 / n, boundary="dirichlet"), quadrature))
        rows.append(
            {k: v for k, v in r.items() if k not in ("uncracked", "cracked", "y")}
            | {"n": n, "quadrature": quadrature, "excess": r["G0_h"] / r["G_c_h"] - 1}
        )
    for a, b in zip(rows[:-1], rows[1:]):
        b["order"] = math.log(a["excess"] / b["excess"]) / math.log(a["horizon_over_height"] / b["horizon_over_height"])
    return rows


def onset_run(n: int, load: float, duration: float) -> dict:
    """The notched strip at ``load * U_c,h``: tip of the crack set per second, and the verdict."""
    model, collar, threshold = pdx.fracture.notched_strip(
        material(n), nodes=n, length=LENGTH, notch_length=NOTCH, load=load, ramp_time=RAMP
    )
    every = int(math.ceil(1.0 / (0.8 * float(model.stable_time_step()))))  # dt <= 0.8 of the stable step, 1 save per s
    zero = jnp.zeros(model.grid.shape)
    t0 = time.perf_counter()
    sol = pdx.simulate(
        model,
        zero,
        zero,
        dt=1.0 / every,
        steps=every * int(duration),
        save_every=every,
        boundary_displacement=collar,
        irreversible=True,
    )
    jax.block_until_ready(sol.u)
    wall = time.perf_counter() - t0
    track = pdx.fracture.track_tips(model, sol, collar=collar)  # irreversible, as the run
    tip = np.array([tips[:count, 0].max() if count else np.nan for tips, count in zip(track["tips"], track["tip_count"])])
    eps, hold = float(model.material.horizon), np.asarray(sol.t) >= RAMP + 0.5 * (duration - RAMP)
    runs = bool(tip[-1] > LENGTH - 2 * eps)
    still = bool(np.ptp(tip[hold]) == 0 and tip[-1] - NOTCH < 2 * eps)
    return {
        "n": n,
        "load_over_Uc_h": load,
        "U_c_h": threshold["load"],
        "horizon": eps,
        "dt": 1.0 / every,
        "steps": every * int(duration),
        "wall_s": wall,
        "t": np.asarray(sol.t).tolist(),
        "tip_x": tip.tolist(),
        "length": np.asarray(track["length"]).tolist(),
        "advance": float(tip[-1] - NOTCH),
        "verdict": "runs" if runs else ("arrested" if still else "undecided"),
        "max_abs_energy_residual": float(np.abs(np.asarray(sol.energy_residual)).max()),
    }


def plot(result: dict, path) -> None:
    plt = harness.pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    for run in result["onset"]:
        style = "-" if run["load_over_Uc_h"] > 1 else "--"
        left.plot(
            run["t"], run["tip_x"], style, label=f"n = {run['n']}, U = {run['load_over_Uc_h']:.2f} U_c,h ({run['verdict']})"
        )
    left.axvline(RAMP, color="0.6", lw=0.8)
    left.set(xlabel="t (s)", ylabel="crack-set tip x (m)", title="notched strip: onset brackets U_c,h")
    left.legend(fontsize=8)
    for quadrature, rows in result["threshold"].items():
        x = [r["horizon_over_height"] for r in rows]
        right.loglog(x, [r["excess"] for r in rows], "o-", label=f"G0,h / G_c,h - 1 ({quadrature})")
    right.loglog(x, [xi * rows[-1]["excess"] / x[-1] for xi in x], "k:", label="slope 1")
    right.set(xlabel="eps / H", ylabel="G0,h / G_c,h - 1", title="discrete threshold -> Griffith")
    right.legend(fontsize=8)
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    p = harness.parser(__doc__, "strip.json", quick="the threshold at n = 12, 24; one onset run at n = 8, held 2 s past the ramp")
    args = p.parse_args(argv)
    with harness.precision(True):
        result = studies(args.quick)
    out = harness.write_json(args.out, result)
    plot(result, pathlib.Path(args.out).with_suffix(".png"))
    print(tables(result))
    return out


def studies(quick: bool) -> dict:
    """The threshold over eps/H (both quadratures) and the onset runs below and above it."""
    t0 = time.perf_counter()
    resolutions = (12, 24) if quick else (12, 24, 48, 96, 192)
    onsets = [(8, 1.01)] if quick else [(n, load) for n in (16, 24) for load in (0.99, 1.01)]
    result: dict = {"note": "shared machine (2 cores, several users): wall times are loaded"}
    result["threshold"] = {q: threshold_table(resolutions, q) for q in ("partial_area", "partial_area_compatible")}
    result["onset"] = [onset_run(n, load, RAMP + 2.0 if quick else 40.0) for n, load in onsets]
    result["total_wall_s"] = time.perf_counter() - t0
    return result


def tables(result: dict) -> str:
    """The two markdown tables: the threshold over eps/H, and the onset runs."""
    head = [
        "quadrature",
        "n",
        "eps/H",
        "U_c,h (m)",
        "U_c,h / U_LEFM,h",
        "G0,h / G_c,h",
        "order",
        "G0 / G_c",
        "max stretch / critical",
    ]
    body = [
        [
            r["quadrature"],
            r["n"],
            f"{r['horizon_over_height']:.4g}",
            f"{r['load']:.6f}",
            f"{r['load'] / r['lefm_load']:.5f}",
            f"{r['G0_h'] / r['G_c_h']:.5f}",
            f"{r['order']:.3f}" if "order" in r else "—",
            f"{r['G0'] / r['G_c']:.5f}",
            f"{r['max_stretch_ratio']:.3f}",
        ]
        for rows in result["threshold"].values()
        for r in rows
    ]
    runs = [
        [r["n"], f"{r['load_over_Uc_h']:.2f}", f"{r['U_c_h']:.5f}", f"{r['advance']:+.3f}", r["verdict"], f"{r['wall_s']:.0f}"]
        for r in result["onset"]
    ]
    return (
        harness.markdown_table(head, body)
        + "\n\n"
        + harness.markdown_table(["n", "U / U_c,h", "U_c,h (m)", "tip advance (m)", "verdict", "wall (s)"], runs)
    )


if __name__ == "__main__":
    main()
