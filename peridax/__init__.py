"""peridax: differentiable nonlinear peridynamics for dynamic brittle fracture in antiplane shear."""

from ._cracks import crack_opening as crack_opening
from ._cracks import opened_crack_energy as opened_crack_energy
from ._cracks import periodic_step as periodic_step
from ._diagnostics import Nucleation as Nucleation
from ._diagnostics import bond_elongation as bond_elongation
from ._diagnostics import critical_bonds as critical_bonds
from ._diagnostics import critical_count as critical_count
from ._diagnostics import critical_stretch as critical_stretch
from ._diagnostics import crack_length as crack_length
from ._diagnostics import damage as damage
from ._diagnostics import lefm_energy as lefm_energy
from ._diagnostics import nucleation as nucleation
from ._diagnostics import unstable_area as unstable_area
from ._diagnostics import unstable_neighborhoods as unstable_neighborhoods
from ._fracture_scenes import mode_iii_edge_crack as mode_iii_edge_crack
from ._fracture_scenes import nucleation_plate as nucleation_plate
from ._fracture_scenes import nucleation_report as nucleation_report
from ._fracture_scenes import track_crack as track_crack
from ._grid import Grid as Grid
from ._influence import AbstractInfluence as AbstractInfluence
from ._influence import Constant as Constant
from ._influence import Linear as Linear
from ._influence import Polynomial as Polynomial
from ._integrate import RunError as RunError
from ._integrate import Solution as Solution
from ._integrate import simulate as simulate
from ._irreversible import bond_history as bond_history
from ._material import Material as Material
from ._model import Model as Model
from ._potentials import AbstractPotential as AbstractPotential
from ._potentials import Arctan as Arctan
from ._potentials import Exponential as Exponential
from ._potentials import Rational as Rational

__version__ = "0.1.0"
