"""Convergence to the small-horizon limit: error tables, fitted rates and a log-log plot.

Run: ``python -m benchmarks convergence`` (``--quick``: eps = 1/8, 1/16 and m = 2, 3).
Writes ``benchmarks/results/convergence.json`` and ``benchmarks/results/convergence.png``.

Studies (periodic unit square, float64, Exponential potential with fp0 = finf = 1):
* eps -> 0 at m = 3, smooth standing mode (1, 1), J constant and linear, plain partial-area
  rule against the compatible one; errors against the exact local mode at t = 0.1, 0.2, 0.3;
* the same with two pre-cracks (error away from an eps-band), against the cracked local mode;
* h -> 0 at fixed eps = 1/8 (m = 2 .. 6) against the continuum peridynamic mode;
* the local reference (five-point Laplacian + Verlet) against the exact local mode;
* one run's error budget from the mode's four frequencies (local, nonlocal, discrete, stepped).
"""

from __future__ import annotations

import math
import pathlib
import time

import numpy as np

import peridax as pdx
from benchmarks import harness

STUDY = dict(time=0.3, saves=3, quadratures=("partial_area", "partial_area_compatible"))


def material(influence):
    return pdx.Material(pdx.Exponential(1.0, 1.0), influence, horizon=0.1)


def as_dict(study: pdx.limit.ConvergenceStudy):
    return dict(
        horizon=study.horizon.tolist(),
        spacing=study.spacing.tolist(),
        time=study.time.tolist(),
        quadratures=list(study.quadratures),
        error=study.error.tolist(),
        rate=study.rate.tolist(),
        modulus_ratio=study.modulus_ratio.tolist(),
        plateau=study.plateau.tolist(),
    )


def local_study(hs):
    mat = material(pdx.Constant())
    c, errors = float(mat.wave_speed), []
    for h in hs:
        n = round(1 / h)
        grid = pdx.Grid((n, n), h)
        phi = np.asarray(pdx.limit.standing_wave(grid, (1, 1)))
        steps = n // 2
        res = pdx.limit.local_reference(
            pdx.limit.LocalModel(mat, grid), phi, np.zeros_like(phi), dt=0.25 / c / steps, steps=steps, save_every=steps
        )
        exact = math.cos(2 * math.pi * math.sqrt(2) * 0.25) * phi
        errors.append(float(np.linalg.norm(res.saved[-1] - exact) / np.linalg.norm(exact)))
    return dict(spacing=list(hs), error=errors, rate=float(np.polyfit(np.log(hs), np.log(errors), 1)[0]))


def budget(eps, m, courant=0.5):
    mat = pdx.Material(pdx.Exponential(1.0, 1.0), pdx.Linear(), horizon=eps)
    grid = pdx.Grid((round(m / eps),) * 2, eps / m)
    model = pdx.Model(mat, grid, "partial_area_compatible")
    dt = courant * float(model.stable_time_step())
    f = pdx.limit.mode_frequencies(model, (1, 1), dt)
    w = {k: float(v) for k, v in f._asdict().items()}
    return dict(
        horizon=eps,
        ratio=m,
        dt=dt,
        frequencies=w,
        relative=dict(
            nonlocal_=w["nonlocal_"] / w["local"] - 1,
            spatial=w["discrete"] / w["nonlocal_"] - 1,
            temporal=w["stepped"] / w["discrete"] - 1,
        ),
    )


def table(title, study, x_name="eps"):
    print(f"\n{title}")
    x = study.spacing if x_name == "h" else study.horizon
    print(
        f"{x_name:>8} "
        + " ".join(f"{q[:22]:>24}" for q in study.quadratures)
        + "   (error at t = "
        + ", ".join(f"{t:g}" for t in study.time)
        + ")"
    )
    for r in range(len(x)):
        print(f"{x[r]:8.5f} " + " ".join(" ".join(f"{e:7.1e}" for e in study.error[q, r]) for q in range(len(study.quadratures))))
    print("    rate " + " ".join(" ".join(f"{v:7.2f}" for v in study.rate[q]) for q in range(len(study.quadratures))))
    if np.all(np.isfinite(study.plateau)):
        print(
            " plateau "
            + " ".join(" ".join(f"{v:7.1e}" for v in study.plateau[q]) for q in range(len(study.quadratures)))
            + f"   (predicted from G_h/G = {', '.join(f'{r:.4f}' for r in study.modulus_ratio[:, -1])})"
        )


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "convergence.json", quick="eps = 1/8, 1/16; m = 2, 3; the local reference at h = 1/8, 1/16")
    args = parser.parse_args(argv)
    with harness.precision(True):
        return studies_of(args)


def studies_of(args) -> dict:
    """Every study, its tables printed; the figure and the JSON written to ``args.out``'s folder."""
    plt = harness.pyplot()
    horizons = [1 / 8, 1 / 16] if args.quick else [1 / 8, 1 / 16, 1 / 32, 1 / 64]
    t0 = time.perf_counter()
    studies = {}
    for name, infl in (("linear", pdx.Linear()), ("constant", pdx.Constant())):
        studies[f"mode_{name}"] = pdx.limit.convergence_study(material(infl), horizons, data="mode", mode=(1, 1), **STUDY)
        table(f"smooth mode (1, 1), J {name}, m = 3: eps -> 0", studies[f"mode_{name}"])
    studies["precrack_linear"] = pdx.limit.convergence_study(
        material(pdx.Linear()), horizons, data="precrack", mode=(1, 0), **STUDY
    )
    table("pre-cracked (two cracks across the square), J linear, m = 3, error beyond an eps-band", studies["precrack_linear"])
    ms = [2, 3] if args.quick else [2, 3, 4, 6]
    studies["fixed_eps"] = pdx.limit.convergence_study(
        material(pdx.Linear()), 1 / 8, spacings=[1 / (8 * m) for m in ms], data="mode", **STUDY
    )
    table(
        "h -> 0 at eps = 1/8 (m = " + ", ".join(map(str, ms)) + "), against the continuum peridynamic mode",
        studies["fixed_eps"],
        "h",
    )
    local = local_study([1 / 8, 1 / 16] if args.quick else [1 / 16, 1 / 32, 1 / 64, 1 / 128])
    print(
        f"\nlocal reference (5-point + Verlet): errors {', '.join(f'{e:.2e}' for e in local['error'])}, rate {local['rate']:.2f}"
    )
    split = budget(1 / 8 if args.quick else 1 / 32, 3)
    print(
        f"error budget at eps = 1/{8 if args.quick else 32}, m = 3 (relative frequency errors): "
        + ", ".join(f"{k} {v:+.2e}" for k, v in split["relative"].items())
    )
    elapsed = time.perf_counter() - t0

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axes[0]
    for key, label, marker in (
        ("mode_linear", "mode, J linear", "o"),
        ("mode_constant", "mode, J constant", "s"),
        ("precrack_linear", "pre-crack, J linear", "^"),
    ):
        s = studies[key]
        for q, style in ((0, "--"), (1, "-")):
            ax.loglog(s.horizon, s.error[q, :, -1], style, marker=marker, label=f"{label}, {s.quadratures[q]}")
    ref = np.asarray(horizons)
    ax.loglog(ref, 0.5 * studies["mode_linear"].error[1, 0, -1] * (ref / ref[0]) ** 2, "k:", label="slope 2")
    ax.set_xlabel("horizon eps (m = eps/h = 3)")
    ax.set_ylabel(f"relative L2 error at t = {STUDY['time']}")
    ax.legend(fontsize=6)
    ax.set_title("eps -> 0 at fixed m")
    ax = axes[1]
    s = studies["fixed_eps"]
    for q, style in ((0, "--o"), (1, "-o")):
        ax.loglog(s.spacing, s.error[q, :, -1], style, label=f"PD, eps = 1/8, {s.quadratures[q]}")
    ax.loglog(local["spacing"], local["error"], "-s", label="local reference (5-point)")
    ax.set_xlabel("spacing h")
    ax.legend(fontsize=7)
    ax.set_title("h -> 0")
    fig.tight_layout()
    harness.save_figure(fig, pathlib.Path(args.out).with_suffix(".png"))
    out = dict(seconds=elapsed, studies={k: as_dict(v) for k, v in studies.items()}, local_reference=local, error_budget=split)
    written = harness.write_json(args.out, out, indent=2)
    print(f"\nwrote {args.out} and its figure ({elapsed:.0f} s)")
    return written


if __name__ == "__main__":
    main()
