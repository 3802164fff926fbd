"""peridax: differentiable nonlinear peridynamics for dynamic brittle fracture in antiplane shear."""

from ._calibrate import Calibration as Calibration
from ._calibrate import calibrate as calibrate
from ._cracks import crack_opening as crack_opening
from ._forward import Constants as Constants
from ._forward import constants as constants
from ._forward import shear_strength as shear_strength
from ._forward import shear_stress as shear_stress
from ._grid import Grid as Grid
from ._identify import Identifiability as Identifiability
from ._influence import AbstractInfluence as AbstractInfluence
from ._influence import Bernstein as Bernstein
from ._influence import Constant as Constant
from ._influence import Linear as Linear
from ._influence import Polynomial as Polynomial
from ._integrate import RunError as RunError
from ._integrate import Solution as Solution
from ._integrate import simulate as simulate
from ._material import Material as Material
from ._model import Model as Model
from ._potentials import AbstractPotential as AbstractPotential
from ._potentials import Arctan as Arctan
from ._potentials import Exponential as Exponential
from ._potentials import Rational as Rational
from ._pulse import arrival_time as arrival_time
from ._pulse import calibrate_by_arrival as calibrate_by_arrival
from . import materials as materials

__version__ = "0.1.0"
