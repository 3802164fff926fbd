"""The LEFM energy inequality of the localization experiment with both quadratures, over eps at m = 3 and over m.

Runs ``fracture.localization_study`` (reversible bonds: the paper's model; the same pre-crack and
body force) with ``quadrature="partial_area"`` and ``"partial_area_compatible"`` (``G_h = G``).
Prints, per run, ``G_h / G``, the minimum over saves of ``GF(0) - int b_t u - GF(t)`` over the
energy scale, and its two parts at the worst save (bulk and crack excess of the Griffith terms
over the peridynamic energy of the bonds they stand for, change since t = 0).

Run:  python -m benchmarks lefm_inequality [--quick]
Writes benchmarks/results/lefm_inequality.json.
"""

from __future__ import annotations

import time

import peridax as pdx
from benchmarks import fracture, harness

QUADRATURES = ("partial_area", "partial_area_compatible")
TIMES = (0.25, 0.5, 0.75, 1.0)
FORCE = 2.0  # the localization experiment's body force amplitude (N/m^3)


def shear_modulus_ratio(m: int, quadrature: str) -> float:
    """``G_h / G`` of the localization runs' material at ``m`` (it depends on ``m`` and the quadrature only)."""
    eps = 1.0 / 8
    material = pdx.calibrate(
        shear_modulus=1.0, wave_speed=1.0, energy_release_rate=0.01, horizon=eps, potential="exponential", influence="linear"
    ).material
    n = 4 * m * 2
    model = pdx.Model(material, pdx.Grid((n, n), eps / m, boundary="dirichlet"), quadrature)
    return float(model.shear_modulus / material.shear_modulus)


def rows(study: dict, m_of, quadrature: str) -> list[dict]:
    """One row per run of a ``localization_study`` result."""
    out = []
    for i, eps in enumerate(study["eps"]):
        m = m_of(i)
        out.append(
            {
                "quadrature": quadrature,
                "eps": eps,
                "m": m,
                "G_h_over_G": shear_modulus_ratio(m, quadrature),
                "margin_min": study["lefm_margin_min"][i],
                "bulk_excess_change": study["bulk_excess_change"][i],
                "crack_excess_change": study["crack_excess_change"][i],
                "max_pd_energy": study["max_pd_energy"][i],
            }
        )
    return out


def main(argv=None) -> dict:
    p = harness.parser(__doc__, "lefm_inequality.json", quick="eps = 1/8 at m = 2 only")
    args = p.parse_args(argv)
    with harness.precision(True):
        return sweeps(args)


def sweeps(args) -> dict:
    """Both sweeps (over eps at m = 3, over m at eps = 1/16; ``--quick``: eps = 1/8 at m = 2), written after each quadrature."""
    ks = () if args.quick else (3, 4, 5, 6)
    ms = (2,) if args.quick else (2, 3, 4, 6)
    k_m = 3 if args.quick else 4  # eps = 1/16 for the sweep over m (1/8 with --quick)
    t0 = time.perf_counter()
    result = {"over_eps_at_m3": [], "over_m_at_eps_1_16": [], "note": "shared machine (2 cores, several users)"}
    for quadrature in QUADRATURES:
        if ks:
            study = fracture.localization_study(ks, TIMES, FORCE, quadrature=quadrature)
            result["over_eps_at_m3"] += rows(study, lambda i: 3, quadrature)
        for m in ms:
            study = fracture.localization_study((k_m,), TIMES, FORCE, m=m, quadrature=quadrature)
            result["over_m_at_eps_1_16"] += rows(study, lambda i, m=m: m, quadrature)
        result["total_wall_s"] = time.perf_counter() - t0
        out = harness.write_json(args.out, result)
    print(table(result))
    return out


def table(result: dict) -> str:
    """The markdown table of both sweeps."""
    header = ["quadrature", "eps", "m", "G_h / G", "min margin", "bulk excess", "crack excess"]
    body = [
        [
            r["quadrature"],
            f"1/{round(1 / r['eps'])}",
            r["m"],
            f"{r['G_h_over_G']:.4f}",
            f"{r['margin_min']:+.3f}",
            f"{r['bulk_excess_change']:+.3f}",
            f"{r['crack_excess_change']:+.3f}",
        ]
        for r in result["over_eps_at_m3"] + result["over_m_at_eps_1_16"]
    ]
    return harness.markdown_table(header, body)


if __name__ == "__main__":
    main()
