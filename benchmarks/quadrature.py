"""Discrete shear modulus G_h / G of each quadrature rule and influence function, by m = eps / h.

G_h / G depends on m alone (scale invariance), so this needs no grid:
``G_h / G = sum_o A_o J(|o| / m) |o| / (2 pi m^3 M_2)`` with ``A_o`` in units of ``h^2``.

    python benchmarks/quadrature.py     # prints the table, writes benchmarks/results/quadrature.json
"""

from __future__ import annotations

import math

import harness
import numpy as np

import peridax as pdx
from peridax.model import QUADRATURES, build_stencil

RATIOS = (1, 2, 3, 4, 6, 8, 12)
INFLUENCES = {"constant": pdx.Constant(), "linear": pdx.Linear()}


def shear_modulus_ratio(m: float, quadrature: str, influence) -> float:
    """``G_h / G`` at ``m = eps / h``."""
    st = build_stencil(m, quadrature)
    J = np.asarray(influence.extension(st.length / m))
    return float(np.sum(st.area * J * st.length) / (2 * math.pi * m**3 * float(influence.moment(2))))


def main() -> None:
    rows = {
        f"{q}/{name}": {m: shear_modulus_ratio(m, q, J) for m in RATIOS} for q in QUADRATURES for name, J in INFLUENCES.items()
    }
    print("G_h / G".ljust(22) + "".join(f"m={m:<7}" for m in RATIOS))
    for key, row in rows.items():
        print(key.ljust(22) + "".join(f"{row[m]:<9.4f}" for m in RATIOS))
    harness.write_json(harness.RESULTS / "quadrature.json", {"G_h_over_G": rows}, indent=2)


if __name__ == "__main__":
    main()
