r"""A few real materials: typical handbook values of ``G``, density and fracture energy, in SI units.

These are **typical values** for a grade of each material, rounded, from
standard handbook data (they vary by grade, temper, temperature and rate by
tens of percent); use your own measurements for real work.

* Elastic constants: Young's modulus ``E`` and Poisson's ratio ``nu`` as
  commonly tabulated, ``G = E / (2 (1 + nu))``.
* Wave speed: ``c_s = sqrt(G / density)`` from those, so that the three
  numbers are consistent (:func:`peridax.calibrate` rejects an inconsistent
  triple).
* Fracture energy: **mode I**, plane strain, ``G_c = K_IC^2 (1 - nu^2) / E``
  from a typical ``K_IC``. The model is antiplane (mode III); mode III
  toughness is rarely tabulated, so the mode I value stands in for it, and the
  table says so in each entry's ``mode``.

The 2D antiplane model carries energies per unit thickness: using these 3D
values means a body of unit thickness (``density`` in kg/m^3, energies in J per
metre of thickness; every ratio, and every calibrated parameter, is the same).
"""

from __future__ import annotations

import dataclasses
import math

from .calibration import Calibration, calibrate


@dataclasses.dataclass(frozen=True)
class MaterialData:
    """Measured constants of one real material (typical values)."""

    name: str
    young_modulus: float  # Pa
    poisson_ratio: float
    density: float  # kg/m^3
    fracture_toughness: float  # K_IC, Pa m^(1/2)
    mode: str
    source: str

    @property
    def shear_modulus(self) -> float:
        """``G = E / (2 (1 + nu))`` in Pa."""
        return self.young_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def wave_speed(self) -> float:
        """``c_s = sqrt(G / density)`` in m/s."""
        return math.sqrt(self.shear_modulus / self.density)

    @property
    def energy_release_rate(self) -> float:
        """``G_c = K_IC^2 (1 - nu^2) / E`` in J/m^2 (mode I, plane strain)."""
        return self.fracture_toughness**2 * (1.0 - self.poisson_ratio**2) / self.young_modulus

    def calibrate(self, horizon: float, **kwargs) -> Calibration:
        """:func:`peridax.calibrate` to this material's ``G``, ``c_s`` and ``G_c`` (density fitted from ``G`` and ``c_s``)."""
        return calibrate(
            shear_modulus=self.shear_modulus,
            wave_speed=self.wave_speed,
            energy_release_rate=self.energy_release_rate,
            horizon=horizon,
            **kwargs,
        )


_MODE = "I (plane strain, from K_IC); mode III toughness is not tabulated for this material"

_ROWS = (  # key, name, E (Pa), nu, density (kg/m^3), K_IC (Pa m^1/2), source
    (
        "pmma",
        "PMMA (cast acrylic)",
        3.0e9,
        0.35,
        1190.0,
        1.0e6,
        "typical handbook values: E about 3 GPa, nu about 0.35, density 1190 kg/m^3, K_IC about 1 MPa m^1/2 "
        "(range roughly 0.7-1.6). Quasi-static modulus: ultrasonic shear waves in PMMA run faster (about 1.3-1.4 km/s), "
        "because the polymer is viscoelastic",
    ),
    (
        "soda_lime_glass",
        "soda-lime glass",
        72.0e9,
        0.22,
        2500.0,
        0.75e6,
        "typical handbook values: E about 70-72 GPa, nu about 0.22, density about 2500 kg/m^3, K_IC about 0.75 MPa m^1/2",
    ),
    (
        "aluminium_7075_t6",
        "aluminium alloy 7075-T6",
        71.7e9,
        0.33,
        2810.0,
        25.0e6,
        "typical handbook values: E 71.7 GPa, nu 0.33, density 2810 kg/m^3; K_IC about 25 MPa m^1/2 "
        "(tabulated between about 20 and 29 depending on product form and crack orientation)",
    ),
)

TABLE: dict[str, MaterialData] = {
    key: MaterialData(name, young, nu, density, toughness, _MODE, source)
    for key, name, young, nu, density, toughness, source in _ROWS
}


def get(name: str) -> MaterialData:
    """The table entry ``name`` (one of ``TABLE``'s keys)."""
    if name not in TABLE:
        raise ValueError(f"name must be one of {', '.join(map(repr, TABLE))}; got {name!r}")
    return TABLE[name]
