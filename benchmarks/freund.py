"""Freund's mode III equation of motion against a simulated crack: suddenly released faces of a pre-stressed body.

A body in uniform antiplane shear ``u = gamma (y - y0)`` (stress ``tau = G_h gamma``) holds
a semi-infinite crack along ``y = y0`` from the left collar to ``x0``; at ``t = 0`` its
faces are released (the notch's bonds are cut in a field that was in equilibrium without
them). By superposition this is the crack-face traction ``-tau H(t)`` problem, whose
stationary-crack release rate is ``G_static(t) = K(t)^2 / (2 G)``, ``K(t) = 2 tau
sqrt(2 c t / pi)``, for a tip at any position ``l`` (docs/fracture.md, "Freund's equation of
motion"). With ``G_c = G_static g(v)``, ``g(v) = sqrt((1 - v/c)/(1 + v/c))``:

    v(t) / c = (t^2 - t_f^2) / (t^2 + t_f^2),   t_f = pi G G_c / (4 c tau^2)   (t > t_f).

Discrete constants throughout (``G_h``, ``c_s`` of the model, ``G_c,h``). The domain,
``1.75 Hd x Hd`` with ``Hd = 3.5 c t_f`` and the tip at ``x0 = Hd``, keeps reflections
(top and bottom collar, the left collar where the crack starts, the right end) away from
the tip until ``t = Hd / c = 3.5 t_f``, where the comparison stops. ``c t_f / eps`` (the
size of the region the tip's field dominates, in horizons) is the resolution parameter;
m = 3, ``G = 1`` Pa, ``rho = 1``, ``G_c = 0.01`` J/m^2, exponential potential, linear ``J``,
irreversible bonds, float32.

    python -m benchmarks freund [--scales 10 20] [--quick]

Where ``benchmarks/results/crack_speed.json`` exists (run it first), the same comparison is
made with the fracture energy the strip measured for a crack running at ``v``,
``Gamma(v) = line + off_line`` per unit advance, in place of ``G_c,h``:
``(t / t_f) g(v) = Gamma(v) / G_c,h``. ``--reuse`` redoes only the comparisons.

Writes ``benchmarks/results/freund.json`` and ``freund.png``.
"""

from __future__ import annotations

import json
import math
import pathlib
import time

import numpy as np

import peridax as pdx
from benchmarks import harness

H, M, G_C = 0.01, 3, 0.01  # spacing (m), eps / h, G_c (J/m^2)


def predicted_speed(t, t_f):
    """``v / c = (t^2 - t_f^2) / (t^2 + t_f^2)`` after ``t_f``, 0 before."""
    t = np.asarray(t, dtype=np.float64)
    return np.where(t > t_f, (t**2 - t_f**2) / (t**2 + t_f**2), 0.0)


def predicted_advance(t, t_f, c):
    """``l(t) - x0 = c [(t - t_f) - 2 t_f (atan(t / t_f) - pi / 4)]`` after ``t_f`` (m)."""
    t = np.asarray(t, dtype=np.float64)
    return np.where(t > t_f, c * ((t - t_f) - 2.0 * t_f * (np.arctan(t / t_f) - math.pi / 4)), 0.0)


def local_speed(t, x, half=2):
    """Slope of a least-squares line through ``x`` over ``2 half + 1`` saves (fewer at the ends)."""
    return np.array(
        [np.polyfit(t[max(0, i - half) : i + half + 1], x[max(0, i - half) : i + half + 1], 1)[0] for i in range(len(t))]
    )


def run(scale: float, saves: int) -> dict:
    """One run with ``c t_f = scale eps``."""
    eps = M * H
    material = pdx.calibrate(shear_modulus=1.0, energy_release_rate=G_C, horizon=eps, density=1.0, influence="linear").material
    probe = pdx.Model(material, pdx.Grid((64, 64), H, boundary="dirichlet"))
    G, c, G_ch = float(probe.shear_modulus), float(probe.wave_speed), float(probe.energy_release_rate)
    t_f = scale * eps / c
    tau = math.sqrt(math.pi * G * G_ch / (4.0 * c * t_f))
    gamma = tau / G
    Hd = 3.5 * c * t_f
    ny = 2 * int(round(Hd / (2 * H)))
    nx = int(round(1.75 * Hd / H))
    y0, x0 = 0.5 * ny * H, round(Hd / H) * H
    model = pdx.Model(material, pdx.Grid((nx, ny), H, boundary="dirichlet"), notch=[[[-2 * eps, y0], [x0, y0]]])
    x = np.asarray(model.grid.coordinates())
    u0 = (gamma * (x[..., 1] - y0)).astype(np.float32)

    def collar(t, xc):
        return gamma * (xc[..., 1] - y0)

    T = Hd / c
    dt = 0.8 * float(model.stable_time_step())
    save_every = max(1, int(math.ceil(T / dt / saves)))
    steps = save_every * saves
    dt = T / steps
    start = time.time()
    sol = pdx.simulate(
        model, u0, np.zeros_like(u0), dt=dt, steps=steps, save_every=save_every, boundary_displacement=collar, irreversible=True
    )
    seconds = time.time() - start
    t = np.asarray(sol.t, dtype=np.float64)
    tip = np.array([max(x0, pdx.fracture.line_tip(model, u, line_y=y0)) for u in np.asarray(sol.u)])
    advance = tip - x0
    v = local_speed(t, advance, half=4) / c
    moving = np.flatnonzero(advance > 2 * eps)
    onset = float(t[moving[0]]) if moving.size else None
    compare = (t > 1.5 * t_f) & (advance > 2 * eps)
    vp = predicted_speed(t, t_f)
    return {
        "scale_ct_f_over_eps": scale,
        "grid": [nx, ny],
        "spacing": H,
        "horizon": eps,
        "G_h": G,
        "c_s": c,
        "G_ch": G_ch,
        "tau": tau,
        "strain_over_critical_of_longest_bond": gamma * math.sqrt(eps) / float(material.potential.rbar),
        "t_f": t_f,
        "reflections_at": T,
        "onset_measured": onset,
        "first_advance_2eps_predicted": _first_advance(t_f, c, 2 * eps),
        "t": t.tolist(),
        "advance": advance.tolist(),
        "speed_over_c": v.tolist(),
        "predicted_speed_over_c": vp.tolist(),
        "predicted_advance": predicted_advance(t, t_f, c).tolist(),
        "speed_rms_error_over_c": float(np.sqrt(np.mean((v[compare] - vp[compare]) ** 2))) if compare.any() else None,
        "speed_max_error_over_c": float(np.max(np.abs(v[compare] - vp[compare]))) if compare.any() else None,
        "compared_saves": int(compare.sum()),
        "advance_at_reflection_measured": float(advance[-1]),
        "advance_at_reflection_predicted": float(predicted_advance(T, t_f, c)),
        "max_speed_over_c": float(np.max(v)),
        "run_seconds": seconds,
    }


def _first_advance(t_f, c, d):
    """Time (s) at which the predicted advance reaches ``d`` (m)."""
    lo, hi = t_f, 10 * t_f
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if predicted_advance(mid, t_f, c) < d else (lo, mid)
    return 0.5 * (lo + hi)


def toughness_curve(strip_json):
    """``(v / c_s, Gamma / G_c,h)`` from the finest resolution of ``crack_speed.json``: energy into the crack per advance.

    ``Gamma = line + off_line`` per unit advance, the strip's measured fracture energy of a
    crack running at ``v``; ``(0, 1)`` (a crack at rest needs ``G_c,h``) is added.
    """
    data = json.loads(pathlib.Path(strip_json).read_text())
    finest = max(r["n"] for r in data["runs"])
    pts = [
        (r["speed_over_cs"], r["load"] * (r["per_advance_over_G0"]["line"] + r["per_advance_over_G0"]["off_line"]))
        for r in data["runs"]
        if r["n"] == finest and r["steady"]
    ]
    v, gamma = (np.array(a) for a in zip(*sorted([(0.0, 1.0), *pts])))
    return finest, v, gamma


def speed_with_toughness(t, t_f, v_pts, gamma_pts):
    """``v(t) / c`` solving ``(t / t_f) g(v) = Gamma(v) / G_c,h`` (Gamma interpolated; 0 before it has a root)."""
    out = []
    for s in np.asarray(t, dtype=np.float64) / t_f:

        def excess(v, s=s):
            return s * math.sqrt((1 - v) / (1 + v)) - float(np.interp(v, v_pts, gamma_pts))

        if excess(0.0) <= 0:
            out.append(0.0)
            continue
        lo, hi = 0.0, float(v_pts[-1])
        if excess(hi) > 0:  # beyond the measured curve: held at its end (flagged by the caller)
            out.append(hi)
            continue
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if excess(mid) > 0 else (lo, mid)
        out.append(0.5 * (lo + hi))
    return np.array(out)


def with_toughness(row, curve):
    """Add the comparison with Freund's equation using the strip's ``Gamma(v)`` instead of ``G_c,h``."""
    finest, v_pts, gamma_pts = curve
    t, v = np.asarray(row["t"]), np.asarray(row["speed_over_c"])
    vp = speed_with_toughness(t, row["t_f"], v_pts, gamma_pts)
    advance = np.asarray(row["advance"])
    compare = (t > 1.5 * row["t_f"]) & (advance > 2 * row["horizon"])
    moving = vp > 0
    integrated = np.concatenate([[0.0], np.cumsum(0.5 * (vp[1:] + vp[:-1]) * np.diff(t))]) * row["c_s"]
    return {
        **row,
        "toughness_from": f"benchmarks/results/crack_speed.json, n = {finest}",
        "toughness_curve": {"v_over_cs": v_pts.tolist(), "gamma_over_G_ch": gamma_pts.tolist()},
        "predicted_speed_with_toughness": vp.tolist(),
        "speed_rms_error_with_toughness": float(np.sqrt(np.mean((v[compare] - vp[compare]) ** 2))) if compare.any() else None,
        "advance_at_reflection_with_toughness": float(integrated[-1]),
        "toughness_prediction_capped": bool(np.any(vp[moving] >= v_pts[-1])),
    }


def figure(rows, path):
    plt = harness.pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for r in rows:
        s = np.asarray(r["t"]) / r["t_f"]
        a.plot(s, r["speed_over_c"], "o-", ms=3, label=f"c t_f = {r['scale_ct_f_over_eps']:g} eps")
        b.plot(s, np.asarray(r["advance"]) / (r["c_s"] * r["t_f"]), "o-", ms=3, label=f"c t_f = {r['scale_ct_f_over_eps']:g} eps")
    s = np.linspace(0, 3.5, 200)
    a.plot(s, predicted_speed(s, 1.0), "k--", label="Freund with G_c,h: (t^2 - t_f^2)/(t^2 + t_f^2)")
    if "predicted_speed_with_toughness" in rows[-1]:
        r = rows[-1]
        a.plot(np.asarray(r["t"]) / r["t_f"], r["predicted_speed_with_toughness"], "k:", label="Freund with the strip's Gamma(v)")
    b.plot(s, predicted_advance(s, 1.0, 1.0), "k--", label="Freund")
    a.set_xlabel("t / t_f")
    a.set_ylabel("v / c_s")
    b.set_xlabel("t / t_f")
    b.set_ylabel("(l - x0) / (c_s t_f)")
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    ap = harness.parser(__doc__, "freund.json", quick="c t_f = 4 eps, 8 saves")
    ap.add_argument("--scales", type=float, nargs="+", default=[10.0, 20.0])
    ap.add_argument("--saves", type=int, default=84)
    ap.add_argument("--reuse", action="store_true", help="reuse the runs in freund.json (only redo the comparisons)")
    args = ap.parse_args(argv)
    if args.quick:
        args.scales, args.saves = [4.0], 8
    start, rows = time.time(), []
    strip = harness.RESULTS / "crack_speed.json"  # the committed steady speeds: the toughness curve Gamma(v)
    curve = toughness_curve(strip) if strip.exists() else None
    old = harness.read_json(args.out)["runs"] if args.reuse else []
    for scale in args.scales:
        r = next((o for o in old if o["scale_ct_f_over_eps"] == scale), None) or run(scale, args.saves)
        rows.append(r if curve is None else with_toughness(r, curve))
        r = rows[-1]
        print(
            f"c t_f = {scale:g} eps, grid {r['grid']}: onset {r['onset_measured']} (LEFM 2-eps advance at {r['first_advance_2eps_predicted']:.4g}), "
            f"v rms err {r['speed_rms_error_over_c']}, max err {r['speed_max_error_over_c']}, advance {r['advance_at_reflection_measured']:.4g} vs "
            f"{r['advance_at_reflection_predicted']:.4g} m ({r['run_seconds']:.0f} s); with Gamma(v): "
            f"v rms err {r.get('speed_rms_error_with_toughness')}, advance {r.get('advance_at_reflection_with_toughness')}",
            flush=True,
        )
    out = {
        "reuse": "runs from an earlier call without --reuse; comparisons redone" if args.reuse else None,
        "note": "2 CPU cores shared with ~8 other jobs (timings are not comparable)",
        "dtype": "float32",
        "runs": rows,
        "seconds": time.time() - start,
    }
    out = harness.write_json(args.out, out)
    figure(rows, pathlib.Path(args.out).with_suffix(".png"))
    return out


if __name__ == "__main__":
    main()
