"""Fracture benchmark: diagnostics' accuracy and cost, the two scenes, and the paper's localization experiment.

Run:  python -m benchmarks fracture [--quick]
Writes benchmarks/results/fracture.json and benchmarks/results/fracture_damage.png.
"""

from __future__ import annotations

import functools
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness


def _model(n, m, boundary="dirichlet", influence=None):
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=influence or pdx.Linear(), horizon=m / n)
    return pdx.Model(mat, pdx.Grid((n, n), 1.0 / n, boundary=boundary))


def _open_jump(model):
    return 2.5 * float(model.material.potential.rbar) * math.sqrt(model.bond_length.max())


def _length_errors(model):
    """Relative errors of crack_length for open straight cracks (length 0.5) at 0/30/45/60 deg and an arc."""
    out = {}
    for angle in (0, 30, 45, 60):
        a = math.radians(angle)
        half = 0.25 * np.array([math.cos(a), math.sin(a)])
        u = pdx.fracture.crack_opening(model.grid, [np.array([0.5, 0.5]) - half, np.array([0.5, 0.5]) + half], _open_jump(model))
        out[f"{angle}deg"] = float(pdx.crack_length(model, u)) / 0.5 - 1
    theta = np.linspace(0.2, 2.6, 97)
    pts = np.stack([0.5 + 0.3 * np.cos(theta), 0.35 + 0.3 * np.sin(theta)], 1)
    u = pdx.fracture.crack_opening(model.grid, pts, _open_jump(model))
    out["arc"] = float(pdx.crack_length(model, u)) / (0.3 * 2.4) - 1
    theta = np.linspace(0, 2 * math.pi, 401)
    pts = np.stack([0.5 + 0.3 * np.cos(theta), 0.5 + 0.3 * np.sin(theta)], 1)
    u = pdx.fracture.crack_opening(model.grid, pts, _open_jump(model))  # closed: a pure step, no tips
    out["circle"] = float(pdx.crack_length(model, u)) / (2 * math.pi * 0.3) - 1
    return out


def crack_length_study(quick):
    fixed_m = {n: _length_errors(_model(n, 3.0)) for n in ((64, 128, 256) if quick else (64, 128, 256, 512))}
    fixed_eps = {m: _length_errors(_model(int(64 * m), float(m))) for m in ((2, 3, 4) if quick else (2, 3, 4, 6))}
    # (results/fracture.json also holds "angular_rule_max_error_by_m", the internal Crofton weights' own error,
    # which needed a private function: the errors above measure the same rule through crack_length)
    return {"m3_by_resolution": fixed_m, "eps_1_64_by_m": fixed_eps}


def crack_energy_study():
    out = {}
    for name, influence in (("constant", pdx.Constant()), ("linear", pdx.Linear())):
        model = _model(96, 3.0, boundary="periodic", influence=influence)
        rows = {}
        for d in ((1, 0), (1, 1), (2, 1), (3, 1)):
            u, length = pdx.fracture.periodic_step(model.grid, d, 1e4)
            measured = float(model.energy(u)) / length
            rows[f"{d[0]},{d[1]}"] = {
                "energy_per_length": measured,
                "vs_opened_crack_energy": measured / float(pdx.fracture.opened_crack_energy(model, math.atan2(d[1], d[0]), 1e4))
                - 1,
                "vs_discrete_Gc": measured / float(model.energy_release_rate) - 1,
                "vs_continuum_Gc": measured / float(model.material.energy_release_rate) - 1,
            }
        out[name] = rows
    return out


def _time(f, *args, repeat=5):
    jax.block_until_ready(f(*args))
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def cost_study(n):
    model = _model(n, 3.0, boundary="periodic")
    u = 0.05 * jax.random.normal(jax.random.PRNGKey(0), model.grid.shape)
    fns = {
        "force": jax.jit(lambda v: model.force(v)),
        "critical_count": jax.jit(lambda v: pdx.fracture.critical_count(model, v)),
        "damage": jax.jit(lambda v: pdx.damage(model, v)),
        "unstable_neighborhoods": jax.jit(lambda v: pdx.unstable_neighborhoods(model, v, reference_length=1.0)),
        "nucleation_36": jax.jit(lambda v: pdx.nucleation(model, v, directions=36)),
        "crack_length": jax.jit(lambda v: pdx.crack_length(model, v)),
        "lefm_energy": jax.jit(lambda v: pdx.lefm_energy(model, v)),
    }
    times = {k: _time(f, u) for k, f in fns.items()}
    # why nucleation reduces over its 36 directions by a chain of maximum (XLA's CPU reduce over a leading axis)
    a = jax.random.normal(jax.random.PRNGKey(1), (36,) + model.grid.shape)
    reduction = {
        "max_over_axis0": _time(jax.jit(lambda a: jnp.max(a, axis=0)), a),
        "chain_of_maximum": _time(jax.jit(lambda a: functools.reduce(jnp.maximum, list(a))), a),
    }
    return {
        "grid": n,
        "bonds_per_node": len(model.offsets),
        "seconds": times,
        "ratio_to_force": {k: t / times["force"] for k, t in times.items()},
        "max_over_36_directions_seconds": reduction,
    }


def path_deviation(model, P: np.ndarray, *, line_y: float, x_from: float, threshold: float = 0.2) -> float:
    """Largest distance (m) of the damage-weighted centroid of a column from ``y = line_y``, over damaged columns past ``x_from``."""
    x = np.asarray(model.grid.coordinates())
    w = np.where(P > threshold, P, 0.0)
    cols = (w.sum(axis=1) > 0) & (x[:, 0, 0] > x_from)
    if not cols.any():
        return 0.0
    yc = (w[cols] * x[cols, :, 1]).sum(axis=1) / w[cols].sum(axis=1)
    return float(np.max(np.abs(yc - line_y)))


def mode_iii_study(resolutions, load):
    out = {}
    for n in resolutions:
        for irreversible in (False, True):
            model, u0, v0, run = pdx.experiments.mode_iii_edge_crack(
                resolution=n, load=load, courant=0.4, irreversible=irreversible
            )
            t0 = time.perf_counter()
            sol = pdx.simulate(model, u0, v0, **run)
            jax.block_until_ready(sol.u)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            jax.block_until_ready(pdx.simulate(model, u0, v0, **run).u)
            second = time.perf_counter() - t0
            track = pdx.experiments.track_crack(model, sol, origin=(0.0, 0.5), collar=run["boundary_displacement"])
            h = model.grid.spacing
            g0 = 2 * float(model.shear_modulus) * (load * pdx.experiments.griffith_displacement(model)) ** 2
            gc = float(model.energy_release_rate)
            key = f"n{n}_{'irreversible' if irreversible else 'reversible'}"
            out[key] = {
                "grid": list(model.grid.shape),
                "steps": run["steps"],
                "wall_s_first_call": first,
                "wall_s_second_call": second,
                "path_deviation_spacings": path_deviation(model, track["damage"], line_y=0.5, x_from=0.5) / h,
                "max_tip_offset_spacings": float(np.abs(track["tip"][:, 1] - 0.5).max() / h),
                "max_speed_over_cs": float(track["speed"].max() / float(model.material.wave_speed)),
                "lefm_steady_speed_over_cs": (g0**2 - gc**2) / (g0**2 + gc**2),
                "max_abs_energy_residual": float(np.abs(np.asarray(sol.energy_residual)).max()),
                "dissipated_final": None if sol.dissipated is None else float(sol.dissipated[-1]),
                "t": track["t"].tolist(),
                "tip_x": track["tip"][:, 0].tolist(),
                "tip_y": track["tip"][:, 1].tolist(),
                "speed": track["speed"].tolist(),
            }
            if n == max(resolutions) and not irreversible:
                damage_field = track["damage"]
                damage_model = model
    return out, (damage_model, damage_field)


def nucleation_study(n):
    model, u0, v0, run = pdx.experiments.nucleation_plate(resolution=n)
    sol = pdx.simulate(model, u0, v0, **run)
    report = pdx.experiments.nucleation_report(model, sol, collar=run["boundary_displacement"])
    report["horizon"] = float(model.material.horizon)
    report["spacing"] = model.grid.spacing
    report["first_critical_sites"] = report["first_critical_sites"][:8]
    xc = model.collar_coordinates()
    P = pdx.damage(model, sol.u[-1], collar=run["boundary_displacement"](sol.t[-1], xc))
    return report, (model, np.asarray(P))


def _griffith_parts(model, u):
    """``(lefm, bulk, crack)``: the Griffith energy, and its two terms' excess over the peridynamic energy of the bonds they stand for."""
    eta = pdx.fracture.bond_elongation(model, u)
    s = eta**2 / jnp.asarray(model.bond_length)[:, None, None]
    broken = pdx.fracture.critical_bonds(model, u)
    pd_broken = jnp.sum(jnp.where(broken, model.grid.cell_area * model.weights[:, None, None] * model.material.potential(s), 0.0))
    lefm = pdx.lefm_energy(model, u)
    crack = model.energy_release_rate * pdx.crack_length(model, u)
    return lefm, (lefm - crack) - (model.energy(u) - pd_broken), crack - pd_broken


def localization_study(ks, times, force, irreversible=False, *, m=3, quadrature="partial_area"):
    """eps_k = 2^-k at ``m`` (default 3) on the unit square (zero collar): same pre-crack, same body force.

    ``u0`` is a tapered pre-crack ``(0.4, 0.5) -> (0.6, 0.5)`` with jump 0.1 m (past critical
    for every horizon here); the body force ``b = force tanh((y - 1/2) / 0.05) exp(-((x - 1/2)/0.25)^2)``
    is constant in time (so ``int b_t u = 0``) and pushes the crack's faces apart. With
    ``irreversible`` the bonds past critical stay softened (the pre-crack cannot heal) and the
    dissipated energy joins the peridynamic energy.
    """
    out = {
        "eps": [],
        "unstable_area": {str(t): [] for t in times},
        "max_pd_energy": [],
        "lefm_margin_min": [],
        "gf0": [],
        "bulk_excess_change": [],
        "crack_excess_change": [],
    }
    out["excess_note"] = (
        "at the save of the smallest margin, change since t = 0 (over the energy scale) of the Griffith terms' excess "
        "over the peridynamic energy of the same bonds: bulk = (G_h/2) int |grad u|^2 - PD(unbroken bonds), "
        "crack = G_c,h length - PD(broken bonds); margin = -(sum of the two) up to the integrator's residual"
    )
    out["area_note"] = (
        (
            "unstable area from the current stretches; for irreversible runs the last save uses the "
            "bond history (kept for the last save only)"
        )
        if irreversible
        else "unstable area from the current stretches"
    )
    out["margin_note"] = "min over saves of GF(0) - int b_t u - GF(t), over max_t (kinetic + |LEFM| + |work|)"
    for k in ks:
        eps = 2.0**-k
        n = m * 2**k
        material = pdx.calibrate(
            shear_modulus=1.0, wave_speed=1.0, energy_release_rate=0.01, horizon=eps, potential="exponential", influence="linear"
        ).material
        model = pdx.Model(material, pdx.Grid((n, n), 1.0 / n, boundary="dirichlet"), quadrature)
        x = model.grid.coordinates()
        taper = jnp.clip((0.4 - jnp.max(jnp.abs(x - 0.5), axis=-1)) / 0.1, 0.0, 1.0)
        taper = jnp.sin(0.5 * jnp.pi * taper) ** 2
        u0 = taper * pdx.fracture.crack_opening(model.grid, [[0.4, 0.5], [0.6, 0.5]], 0.1)

        body = force * jnp.tanh((x[..., 1] - 0.5) / 0.05) * jnp.exp(-(((x[..., 0] - 0.5) / 0.25) ** 2))

        dt = 0.8 * float(model.stable_time_step())
        every = int(math.ceil(min(np.diff([0.0] + list(times))) / dt))
        steps = every * int(round(max(times) / (every * dt)))
        sol = pdx.simulate(
            model, u0, jnp.zeros_like(u0), dt=dt, steps=steps, save_every=every, body_force=body, irreversible=irreversible
        )
        ts = np.asarray(sol.t)
        if irreversible:  # the history is kept for the last save only: the broken set there, and now-critical bonds before
            hist = pdx.fracture.bond_history(sol)
            area = jax.jit(jax.vmap(lambda v: pdx.fracture.unstable_area(model, v, reference_length=1.0)))(sol.u)  # noqa: B023 (called within this iteration)
            at_rest = jnp.zeros(model.padded_shape, sol.u.dtype)  # the dirichlet collar is held at zero
            area = area.at[-1].set(
                pdx.fracture.unstable_area(model, sol.u[-1], reference_length=1.0, collar=at_rest, history=hist)
            )
        else:
            area = jax.jit(jax.vmap(lambda v: pdx.fracture.unstable_area(model, v, reference_length=1.0)))(sol.u)  # noqa: B023 (called within this iteration)
        lefm, bulk, crack = (np.asarray(a) for a in jax.jit(jax.vmap(lambda v: _griffith_parts(model, v)))(sol.u))  # noqa: B023 (called within this iteration)
        gf = np.asarray(sol.kinetic) + lefm - np.asarray(sol.work)
        margin = gf[0] - np.asarray(sol.load_work) - gf  # >= 0 when GF(t) <= GF(0) - int b_t u
        scale = max(float(np.max(np.asarray(sol.kinetic) + np.abs(lefm) + np.abs(np.asarray(sol.work)))), 1e-300)
        worst = int(np.argmin(margin))
        out["bulk_excess_change"].append(float((bulk[worst] - bulk[0]) / scale))
        out["crack_excess_change"].append(float((crack[worst] - crack[0]) / scale))
        out["eps"].append(eps)
        for t in times:
            out["unstable_area"][str(t)].append(float(np.asarray(area)[np.argmin(np.abs(ts - t))]))
        out["max_pd_energy"].append(float(jnp.max(sol.potential if sol.dissipated is None else sol.potential + sol.dissipated)))
        out["lefm_margin_min"].append(float(margin.min() / scale))
        out["gf0"].append(float(gf[0]))
    slopes = {}
    for t in times:
        a = np.asarray(out["unstable_area"][str(t)])
        ok = a > 0
        slopes[str(t)] = float(np.polyfit(np.log(np.asarray(out["eps"])[ok]), np.log(a[ok]), 1)[0]) if ok.sum() >= 2 else None
    out["fitted_slope"] = slopes
    return out


def plot(damage_models, path):
    plt = harness.pyplot()
    fig, axes = plt.subplots(len(damage_models), 1, figsize=(7, 3.6 * len(damage_models)))
    for ax, (title, (model, P)) in zip(np.atleast_1d(axes), damage_models.items()):
        lx, ly = model.grid.extent
        im = ax.imshow(np.asarray(P).T, origin="lower", extent=(0, lx, 0, ly), vmin=0, vmax=1, cmap="magma")
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        fig.colorbar(im, ax=ax, label="damage P")
    fig.tight_layout()
    harness.save_figure(fig, path)


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "fracture.json", quick="smaller sweeps (minutes: a smoke run)")
    args = parser.parse_args(argv)
    with harness.precision(True):
        return studies(args.quick, pathlib.Path(args.out))


def studies(q: bool, path: pathlib.Path) -> dict:
    """Every study (``q``: smaller sweeps), the results written after each group, and the damage figure beside them."""
    result: dict = {}
    t0 = time.perf_counter()

    def save():
        result["total_wall_s"] = time.perf_counter() - t0
        result["machine"] = harness.write_json(path, result)["machine"]

    result["crack_length"] = crack_length_study(q)
    result["opened_crack_energy"] = crack_energy_study()
    result["diagnostic_cost"] = cost_study(128 if q else 256)
    save()
    result["mode_iii"], mode_damage = mode_iii_study((16, 24) if q else (24, 48), load=1.4)
    result["nucleation"], nuc_damage = nucleation_study(24 if q else 48)
    save()
    ks = (3, 4, 5) if q else (3, 4, 5, 6)
    result["localization"] = localization_study(ks, (0.25, 0.5, 0.75, 1.0), force=2.0)
    save()
    result["localization_irreversible"] = localization_study(ks, (0.25, 0.5, 0.75, 1.0), force=2.0, irreversible=True)
    save()
    plot(
        {"mode III edge crack (final damage)": mode_damage, "nucleation at a clamped inclusion (final damage)": nuc_damage},
        harness.beside(path, "fracture_damage.png"),
    )
    _print(result)
    return result


def _print(r):
    print(f"machine: {r['machine']}")
    print("crack_length relative error, m = 3:")
    for n, row in r["crack_length"]["m3_by_resolution"].items():
        print(f"  n = {n:4d}: " + "  ".join(f"{k} {v:+.2%}" for k, v in row.items()))
    print("crack_length relative error, eps = 1/64:")
    for m, row in r["crack_length"]["eps_1_64_by_m"].items():
        print(f"  m = {m}: " + "  ".join(f"{k} {v:+.2%}" for k, v in row.items()))
    c = r["diagnostic_cost"]
    print(f"diagnostic cost on {c['grid']}^2 ({c['bonds_per_node']} bonds/node), relative to one force evaluation:")
    for k, v in c["ratio_to_force"].items():
        print(f"  {k:24s} {v:6.2f}x  ({c['seconds'][k] * 1e3:.2f} ms)")
    print(
        "  max over 36 directions: " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in c["max_over_36_directions_seconds"].items())
    )
    print("mode III edge crack:")
    for k, v in r["mode_iii"].items():
        print(
            f"  {k:18s} wall {v['wall_s_first_call']:6.1f} s (2nd call {v['wall_s_second_call']:5.1f} s)  dev {v['path_deviation_spacings']:.2f} h"
            f"  v_max/c_s {v['max_speed_over_cs']:.2f} (LEFM {v['lefm_steady_speed_over_cs']:.2f})  |residual| {v['max_abs_energy_residual']:.1e}"
        )
    nuc = r["nucleation"]
    print(
        f"nucleation: onset t = {nuc['onset_time']:.2f} s, A_nu argmax {nuc['distance']:.3f} m from the first critical bond (eps = {nuc['horizon']:.3f}), direction off by {nuc['angle_deg']:.1f} deg"
    )
    for key in ("localization", "localization_irreversible"):
        loc = r[key]
        print(f"{key}: eps = " + ", ".join(f"{e:.4f}" for e in loc["eps"]))
        for t, a in loc["unstable_area"].items():
            print(f"  t = {t}: area " + ", ".join(f"{x:.2e}" for x in a) + f"   slope {loc['fitted_slope'][t]}")
        print("  max PD energy " + ", ".join(f"{x:.3e}" for x in loc["max_pd_energy"]))
        print("  min LEFM margin / energy scale " + ", ".join(f"{x:+.2e}" for x in loc["lefm_margin_min"]))
        print(
            "  its parts: bulk excess change "
            + ", ".join(f"{x:+.2e}" for x in loc["bulk_excess_change"])
            + "; crack excess change "
            + ", ".join(f"{x:+.2e}" for x in loc["crack_excess_change"])
        )
    print(f"total {r['total_wall_s']:.0f} s")


if __name__ == "__main__":
    main()
