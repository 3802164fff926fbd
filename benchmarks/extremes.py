"""Stability map: which runs stay finite, their energy-balance residual and float32 error, at the extremes.

Each case builds a model and initial data, runs ``simulate`` in float64 and float32 (``throw=False``),
and records: finite, where a health check stopped it (the default energy alarm,
``max_energy_residual = 1``: step, check, value; outcome "stopped"), ``max |energy_residual|``, the float32 run's relative L2 error
against the float64 one at the end, and wall time (compile included). Construction errors are
recorded as "refused" with their message. Cases:

* horizon from 1e-4 to 1 of the body size, for a 1 mm body and a 1 km body (lengths in m);
* m = eps / h = 1 ... 20;
* dt = 0.5 ... 1.0 times ``model.stable_time_step()`` (broadband initial data, 4000 steps);
* jumps across a pre-crack of 1e-8 ... 1e8 critical stretches; displacements and velocities up to 1e6;
* moduli 1 MPa ... 1 TPa and fracture energies 1 mJ/m^2 ... 1 MJ/m^2;
* 10^6 steps on a 16 x 16 grid: energy residual drift, float32 with plain and with compensated
  (Kahan) updates of u and v, against float64; where the default alarm stops the library's runs, and
  their residual at every save.

``--merge`` puts the groups of the part files of parallel ``--only`` runs into extremes.json (the
other groups kept; each merged group's machine under ``machine_by_group``).

``--reproduce N R STEPS SAVE_EVERY linear|nonlinear``: the energy alarm's reproducers (noise on an
N^2 Dirichlet plate at R times the stable step, alarm off; :func:`reproduce_alarm`), each case
recorded in ``alarm_reproducers.json`` beside ``--out``.

Usage: ``python -m benchmarks extremes [--quick]`` (``--quick``: a few cases, 10^4 long-run steps).
"""

from __future__ import annotations

import json
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import peridax as pdx
from benchmarks import harness

G, GC, RHO = 3e10, 10.0, 2500.0  # glass-like defaults: Pa, J/m^2, kg/m^3
M2 = 1.0 / 12.0  # second moment of the linear influence function


def material(horizon, shear_modulus=G, energy_release_rate=GC, potential=pdx.Exponential):
    pot = potential(fp0=shear_modulus / (2 * math.pi * M2), finf=energy_release_rate / (4 * M2))
    return pdx.Material(potential=pot, influence=pdx.Linear(), horizon=horizon, density=RHO)


def standing_wave(model, amplitude=0.1):
    """``A sin(2 pi x / L) sin(2 pi y / L)`` on the grid, its shortest bonds at ``amplitude`` critical stretches."""
    h, (lx, _) = model.grid.spacing, model.grid.extent
    x = model.grid.coordinates()
    a = amplitude * float(model.material.critical_stretch(h)) * lx / (2 * math.pi * h)
    return a * jnp.sin(2 * math.pi * x[..., 0] / lx) * jnp.sin(2 * math.pi * x[..., 1] / lx)


def run(make, steps=200, saves=10, dt_factor=0.9):
    """Both dtypes of one case; ``make()`` returns ``(model, u0, v0)`` or raises ValueError (refused)."""
    start = time.perf_counter()
    try:
        model, u0, v0 = make()
    except ValueError as error:
        return {"outcome": "refused", "message": str(error)}
    dt = dt_factor * float(model.stable_time_step())
    out, ref = {}, None
    for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
        sol = pdx.simulate(model, u0.astype(dtype), v0.astype(dtype), dt=dt, steps=steps, save_every=steps // saves, throw=False)
        u = np.asarray(sol.u[-1], np.float64)
        ref = u if ref is None else ref
        res = np.asarray(sol.energy_residual, np.float64)
        half = len(res) // 2
        stopped = int(sol.first_bad_step) >= 0  # a check (the default energy alarm included) stopped the run
        out[name] = {
            "finite": bool(np.all(np.isfinite(u))),
            "stopped": None if not stopped else _stop(sol),
            "energy_residual": float(np.max(np.abs(res))) if np.all(np.isfinite(res)) else float("nan"),
            # velocity Verlet's energy error oscillates with amplitude O((w dt)^2) and does not grow
            "residual_growth": float(np.max(np.abs(res[half:])) / max(np.max(np.abs(res[1 : half + 1])), 1e-300)),
            "error_vs_float64": float(np.linalg.norm(u - ref) / max(np.linalg.norm(ref), 1e-300)),
        }
    if not all(d["finite"] for d in out.values()):
        outcome = "fails"
    elif any(d["stopped"] for d in out.values()):
        outcome = "stopped"
    elif out["float32"]["error_vs_float64"] > 1e-2 or any(d["residual_growth"] > 2 for d in out.values()):
        outcome = "degraded"
    else:
        outcome = "ok"
    out.update(outcome=outcome, dt_over_stable=dt_factor, steps=steps, wall_s=time.perf_counter() - start)
    return out


def _stop(sol):
    """Where a check stopped a run (``throw=False``): the step, the check and its quantity."""
    check = pdx.integrate.CHECKS[int(sol.bad_check)]
    return {"step": int(sol.first_bad_step), "check": check, "value": float(sol.bad_value)}


def periodic(n, h, horizon, **kw):
    return pdx.Model(material(horizon, **kw), pdx.Grid((n, n), h))


def horizon_cases(quick):
    cases = {}
    for body, unit in ((1e-3, "1 mm"), (1e3, "1 km")):
        for ratio in (1e-4, 1e-2, 1.0) if quick else (1e-4, 1e-3, 1e-2, 1e-1, 0.3, 1.0):
            eps = ratio * body
            h = eps / 3
            n = int(min(32, round(body / h)))  # a periodic patch of the body when it has more nodes than that

            def make(n=n, h=h, eps=eps):
                model = periodic(n, h, eps)
                return model, standing_wave(model), jnp.zeros((n, n))

            cases[f"horizon {ratio:g} of a {unit} body (patch {n}^2)"] = run(make)
    return cases


def ratio_cases(quick, only=None):
    cases = {}
    for m in only or ((1, 3, 6) if quick else (1, 1.5, 2, 3, 6, 12, 20)):
        n = 48

        def make(m=m, n=n):
            model = periodic(n, 1e-3 / n, m * 1e-3 / n)
            return model, standing_wave(model), jnp.zeros((n, n))

        cases[f"m = {m:g}"] = run(make, steps=400, saves=40)
    return cases


def time_step_cases(quick):
    cases = {}
    n = 32
    model = periodic(n, 1e-3 / n, 3e-3 / n)
    noise = jax.random.normal(jax.random.PRNGKey(1), (n, n)) * 0.01 * float(model.material.critical_stretch(1e-3 / n))
    for factor in (0.5, 1.0) if quick else (0.5, 0.9, 0.99, 1.0):
        cases[f"dt = {factor:g} stable, broadband"] = run(
            lambda: (model, noise, jnp.zeros((n, n))), steps=4000, saves=40, dt_factor=factor
        )
    try:
        pdx.simulate(model, noise, 0 * noise, dt=1.01 * float(model.stable_time_step()), steps=1)
    except ValueError as error:
        cases["dt = 1.01 stable"] = {"outcome": "refused", "message": str(error)}
    return cases


def loading_cases(quick):
    cases = {}
    n, h = 32, 1e-3 / 32
    model = pdx.Model(material(3 * h), pdx.Grid((n, n), h, boundary="free"))
    crit = float(model.material.critical_stretch(h))
    rate = crit * float(model.material.wave_speed) / (3 * h)  # a bond reaching critical in one horizon's wave transit
    for jump in (1e-8, 1.0, 1e8) if quick else (1e-8, 1e-4, 1.0, 1e4, 1e8):
        u0 = pdx.fracture.crack_opening(model.grid, [[0.3e-3, 0.5e-3], [0.7e-3, 0.5e-3]], jump * crit)
        cases[f"pre-crack jump {jump:g} crit"] = run(lambda u0=u0: (model, u0, jnp.zeros((n, n))))
    for scale in (1e-8, 1.0, 1e6) if quick else (1e-8, 1e-4, 1.0, 1e3, 1e6):
        key_u, key_v = jax.random.split(jax.random.PRNGKey(2))
        u0, v0 = (scale * s * jax.random.normal(k, (n, n)) for s, k in ((crit, key_u), (rate, key_v)))
        cases[f"random u, v at {scale:g} crit"] = run(lambda u0=u0, v0=v0: (model, u0, v0))
    return cases


def material_cases(quick):
    cases = {}
    n, h = 24, 1e-3 / 24
    for g in (1e6, 1e12) if quick else (1e6, 1e9, 1e12):
        for gc in (1e-3, 1e6) if quick else (1e-3, 1.0, 1e6):

            def make(g=g, gc=gc):
                model = periodic(n, h, 3 * h, shear_modulus=g, energy_release_rate=gc)
                return model, standing_wave(model), jnp.zeros((n, n))

            cases[f"G = {g:g} Pa, G_c = {gc:g} J/m^2"] = run(make)
    return cases


def long_run(steps, dt_factor):
    """Energy residual drift over ``steps`` steps on a 16^2 periodic grid: float64, float32, float32 compensated."""
    n, h = 16, 1e-3 / 16
    model = periodic(n, h, 3 * h)
    u0 = standing_wave(model, amplitude=0.3) + 0.01 * jax.random.normal(jax.random.PRNGKey(3), (n, n)) * float(
        model.material.critical_stretch(h)
    )
    dt = dt_factor * float(model.stable_time_step())
    saves = 100
    out = {}
    for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
        start = time.perf_counter()
        sol = pdx.simulate(
            model, u0.astype(dtype), jnp.zeros((n, n), dtype), dt=dt, steps=steps, save_every=steps // saves, throw=False
        )
        res = np.abs(np.asarray(exact_residual(model, sol.u, sol.v)))
        out[name] = {
            "finite": bool(np.all(np.isfinite(np.asarray(sol.u)))),
            "stopped": None if bool(sol.healthy) else _stop(sol),  # the default energy alarm (throw=False: the run goes on)
            "residual_end": float(res[-1]),
            "residual_max": float(res.max()),
            "residual_library": float(np.max(np.abs(sol.energy_residual))),
            "residual_library_at_saves": [float(f"{r:.4g}") for r in np.abs(np.asarray(sol.energy_residual, np.float64))],
            "save_every": steps // saves,
            "wall_s": time.perf_counter() - start,
        }
    start = time.perf_counter()
    us, vs = compensated_verlet(
        model, u0.astype(jnp.float32), jnp.zeros((n, n), jnp.float32), jnp.float32(dt), steps // saves, saves
    )
    res = np.abs(np.asarray(exact_residual(model, us, vs)))
    out["float32 compensated"] = {
        "finite": bool(np.all(np.isfinite(us))),
        "residual_end": float(res[-1]),
        "residual_max": float(res.max()),
        "wall_s": time.perf_counter() - start,
    }
    return {"steps": steps, "grid": f"{n}^2", "dt_over_stable": dt_factor, **out}


def exact_residual(model, us, vs):
    """``(E(t) - E(0)) / E(0)`` evaluated in float64 from the saved states (whatever their dtype)."""
    us, vs = (jnp.asarray(a, jnp.float64) for a in (us, vs))
    energy = jax.vmap(model.energy)(us) + 0.5 * float(model.material.density) * model.grid.cell_area * jnp.sum(vs**2, axis=(1, 2))
    return (energy - energy[0]) / energy[0]


@jax.jit
def _kahan(total, compensation, increment):
    y = increment - compensation
    t = total + y
    return t, (t - total) - y


def compensated_verlet(model, u, v, dt, every, saves):
    """Velocity Verlet with Kahan-compensated updates of ``u`` and ``v`` (float32 state, float32 force)."""
    rho = jnp.float32(model.material.density)

    def step(carry, _):
        u, cu, v, cv, a = carry
        v, cv = _kahan(v, cv, 0.5 * dt * a)
        u, cu = _kahan(u, cu, dt * v)
        a = model.force(u) / rho
        v, cv = _kahan(v, cv, 0.5 * dt * a)
        return (u, cu, v, cv, a), None

    def chunk(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=every)
        return carry, (carry[0], carry[2])

    zero = jnp.zeros_like(u)
    carry = (u, zero, v, zero, model.force(u) / rho)
    _, (us, vs) = jax.jit(lambda c: jax.lax.scan(chunk, c, None, length=saves))(carry)
    return jnp.concatenate([u[None], us]), jnp.concatenate([v[None], vs])


def summation():
    """float32 energy of a 512^2 field (XLA's reductions): relative error against the float64 energy."""
    n = 512
    model = periodic(n, 1e-3 / n, 3e-3 / n)
    u = standing_wave(model, amplitude=0.5) + 0.05 * jax.random.normal(jax.random.PRNGKey(4), (n, n)) * float(
        model.material.critical_stretch(1e-3 / n)
    )
    energy = jax.jit(lambda u: model.energy(u))
    e32, e64 = float(energy(u.astype(jnp.float32))), float(energy(u))
    return {"grid": f"{n}^2", "float32_energy_rel_error": abs(e32 - e64) / abs(e64)}


def _cases(results):
    """``(name, case, float64, float32, residual growth)`` of every stability case (``None``s for refused ones)."""
    for group, cases in results.items():
        if not isinstance(cases, dict) or group.startswith(("machine", "long_run")) or group == "summation":
            continue
        for name, c in cases.items():
            if c["outcome"] == "refused":
                yield name, c, None, None, None
                continue
            f64, f32 = c["float64"], c["float32"]
            yield name, c, f64, f32, max(f64["residual_growth"], f32["residual_growth"])


def _cells(name, c, f64, f32, growth, markdown: bool) -> list:
    """One case's cells: refused (its message), or outcome, (steps,) residuals, growth, float32 error, (wall time)."""
    if f64 is None:
        return [name, f"refused: {c['message'].split(';')[0]}" if markdown else f"refused  {c['message'][:70]}"]
    error = f"{f32['error_vs_float64']:.1e}" if markdown else f"{f32['error_vs_float64']:.2e}"
    cells = [f"{f64['energy_residual']:.2e}", f"{f32['energy_residual']:.2e}", f"{growth:.2f}", error]
    return [name, c["outcome"], c["steps"], *cells] if markdown else [name, c["outcome"], *cells, f"{c['wall_s']:.1f}"]


def table(results):
    lines = [
        f"{'case':46s} {'outcome':8s} {'f64 resid':>10s} {'f32 resid':>10s} {'growth':>7s} {'f32 error':>10s} {'wall s':>7s}"
    ]
    for case in _cases(results):
        cells = _cells(*case, markdown=False)
        if len(cells) == 2:
            lines.append(f"{cells[0]:46s} {cells[1]}")
            continue
        name, outcome, f64, f32, growth, error, wall = cells
        lines.append(f"{name:46s} {outcome:8s} {f64:>10s} {f32:>10s} {growth:>7s} {error:>10s} {wall:>7s}")
    return "\n".join(lines)


def markdown(results):
    """The stability map as a markdown table (for docs/stability.md)."""
    header = ["case", "outcome", "steps", "f64 residual", "f32 residual", "residual growth", "f32 error vs f64"]
    rows = [(cells + [""] * 5)[:7] for cells in (_cells(*case, markdown=True) for case in _cases(results))]
    return harness.markdown_table(header, rows)


def reproduce_alarm(n: int, r: float, steps: int, every: int, regime: str) -> dict:
    """The energy alarm's reproducer: noise on an ``n^2`` Dirichlet plate at ``r`` times the stable step, alarm off.

    Noise of half the critical stretch over one spacing (``linear``) or ``u = 0.5 s_c`` in m
    (``nonlinear``, the regime where 0.999 of the stable step blows up), float64. Returns max
    ``|u|`` at the start and the end, the largest ``|energy residual|`` (relative to the energy put
    in) and the first step past the default bound.
    """
    mat = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=0.05), influence=pdx.Linear(), horizon=3.0 / n)
    model = pdx.Model(mat, pdx.Grid((n, n), 1.0 / n))
    amplitude = 0.5 * float(mat.critical_stretch(1.0 / n)) * (1.0 / n if regime == "linear" else 1.0)
    u0 = amplitude * jax.random.uniform(jax.random.PRNGKey(0), (n, n), minval=-1, maxval=1)
    dt = r * float(model.stable_time_step())
    start = time.perf_counter()
    kw = dict(dt=dt, steps=steps, save_every=every, allow_unstable=r > 1, throw=False, max_energy_residual=None)
    sol = pdx.simulate(model, u0, jnp.zeros_like(u0), **kw)
    res, peak = np.asarray(sol.energy_residual), np.abs(np.asarray(sol.u)).max(axis=(1, 2))
    past = np.flatnonzero(~(np.abs(res) <= pdx.integrate.MAX_ENERGY_RESIDUAL))
    first = f"step {int(past[0]) * every}" if past.size else "never"
    wall = time.perf_counter() - start
    print(
        f"{n}^2, {r} x stable, {steps} steps, {regime}: max |u| {peak[0]:.3g} -> {peak[-1]:.3g} m, "
        f"max |residual| {np.nanmax(np.abs(res)):.3g}, past the default bound: {first} ({wall:.0f} s)"
    )
    case = {"max_u_start": float(peak[0]), "max_u_end": float(peak[-1]), "max_residual": float(np.nanmax(np.abs(res)))}
    return case | {"first_step_past_default_bound": int(past[0]) * every if past.size else None, "wall_s": wall}


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "extremes.json", markdown=True, quick="a few cases, 10^4 long-run steps")
    parser.add_argument("--only", default=None, help="comma-separated groups")
    parser.add_argument("--merge", action="store_true", help="merge the part files written by parallel --only runs")
    parser.add_argument(
        "--m", default=None, help="comma-separated m values: rerun only these ratio cases, merged into extremes.json"
    )
    parser.add_argument(
        "--reproduce",
        nargs=5,
        metavar=("N", "R", "STEPS", "SAVE_EVERY", "REGIME"),
        help="the energy alarm's reproducer (REGIME linear or nonlinear), recorded in alarm_reproducers.json beside --out",
    )
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(harness.read_json(args.out)))
        return harness.read_json(args.out)
    with harness.precision(True):
        return _run(args)


def _run(args) -> dict:
    if args.reproduce:
        n, r, steps, every, regime = args.reproduce
        if regime not in ("linear", "nonlinear"):
            raise ValueError(f"extremes --reproduce: REGIME is {regime!r}; use linear or nonlinear")
        case = reproduce_alarm(int(n), float(r), int(steps), int(every), regime)
        return harness.record_case(harness.beside(args.out, "alarm_reproducers.json"), " ".join(args.reproduce), case)
    steps = 10_000 if args.quick else 1_000_000
    groups = {
        "horizon": lambda: horizon_cases(args.quick),
        "ratio": lambda: ratio_cases(args.quick),
        "time_step": lambda: time_step_cases(args.quick),
        "loading": lambda: loading_cases(args.quick),
        "material": lambda: material_cases(args.quick),
        "long_run_0.9": lambda: long_run(steps, 0.9),
        "long_run_0.7": lambda: long_run(steps, 0.7),
        "long_run_0.5": lambda: long_run(steps, 0.5),
        "summation": summation,
    }
    path = pathlib.Path(args.out)
    results_dir = path.parent
    if args.merge:  # the groups of the part files written by parallel --only runs replace theirs in extremes.json
        parts = sorted(results_dir.glob("extremes.part-*"))
        results = harness.read_json(path) if path.exists() else {}
        for part in parts:
            new = json.loads(part.read_text())
            machine = new.pop("machine")
            results.update(new)
            results.setdefault("machine_by_group", {}).update({group: machine for group in new})
            part.unlink()
        ordered = {k: results[k] for k in ["machine", *groups] if k in results}
        ordered |= {k: v for k, v in results.items() if k not in ordered}  # the note, the machine of each rerun group
        path.write_text(json.dumps(ordered, indent=1))
        print(f"merged {len(parts)} parts into {path}")
        return ordered
    if args.m:
        results = harness.read_json(path)
        results["ratio"].update(ratio_cases(False, [float(m) for m in args.m.split(",")]))
        path.write_text(json.dumps(results, indent=1))
        print(table({"ratio": results["ratio"]}))
        return results
    wanted = args.only.split(",") if args.only else list(groups)
    results = {"machine": harness.machine()}
    for group in wanted:
        results[group] = groups[group]()
        if group.startswith("long_run") or group == "summation":
            print(group, json.dumps(results[group], indent=1), flush=True)
        else:
            print(table({group: results[group]}), flush=True)
    if args.only:
        path = results_dir / f"extremes.part-{'-'.join(wanted)}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1))
    print(f"wrote {path}")
    return results


if __name__ == "__main__":
    main()
