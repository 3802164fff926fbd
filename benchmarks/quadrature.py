"""Discrete shear modulus G_h / G of each quadrature rule and influence function, by m = eps / h.

G_h / G depends on m alone (scale invariance): ``G_h / G = sum_o A_o J(|o| / m) |o| / (2 pi m^3 M_2)``
with ``A_o`` in units of ``h^2``, read here as ``Model.shear_modulus / Material.shear_modulus`` of
a model at spacing ``h = 1/64`` (any spacing gives the same ratio).

    python -m benchmarks quadrature     # prints the table, writes benchmarks/results/quadrature.json
"""

from __future__ import annotations

from benchmarks import harness

RATIOS = (1, 2, 3, 4, 6, 8, 12)
QUADRATURES = ("partial_area", "full", "partial_area_compatible", "full_compatible")  # peridax.Model's quadrature rules
N = 64  # nodes per side: more than the widest stencil (2 m + 1 at m = 12)


def shear_modulus_ratio(m: float, quadrature: str, influence) -> float:
    """``G_h / G`` at ``m = eps / h``: the discrete model's shear modulus over the continuum material's."""
    import peridax as pdx

    h = 1.0 / N
    material = pdx.Material(potential=pdx.Exponential(fp0=1.0, finf=1.0), influence=influence, horizon=m * h)
    try:
        model = pdx.Model(material, pdx.Grid((N, N), h), quadrature=quadrature)
    except ValueError as why:  # every bond at the horizon (J = 0 there, as the linear J at m = 1): G_h = 0
        if "sees no bond" not in str(why):
            raise
        return 0.0
    return float(model.shear_modulus / material.shear_modulus)


def main(argv=None) -> dict:
    args = harness.parser(__doc__, "quadrature.json", quick="m = 1 and 3 only").parse_args(argv)
    import peridax as pdx

    ratios = (1, 3) if args.quick else RATIOS
    influences = {"constant": pdx.Constant(), "linear": pdx.Linear()}
    rows = {
        f"{q}/{name}": {m: shear_modulus_ratio(m, q, J) for m in ratios} for q in QUADRATURES for name, J in influences.items()
    }
    print("G_h / G".ljust(26) + "".join(f"m={m:<7}" for m in ratios))
    for key, row in rows.items():
        print(key.ljust(26) + "".join(f"{row[m]:<9.4f}" for m in ratios))
    return harness.write_json(args.out, {"G_h_over_G": rows}, indent=2)
