"""peridax: differentiable nonlinear peridynamics for dynamic brittle fracture in antiplane shear."""

from ._convergence import ConvergenceStudy as ConvergenceStudy
from ._convergence import convergence_study as convergence_study
from ._cracks import crack_opening as crack_opening
from ._grid import Grid as Grid
from ._influence import AbstractInfluence as AbstractInfluence
from ._influence import Constant as Constant
from ._influence import Linear as Linear
from ._influence import Polynomial as Polynomial
from ._integrate import RunError as RunError
from ._integrate import Solution as Solution
from ._integrate import simulate as simulate
from ._limit import LocalModel as LocalModel
from ._limit import ModeFrequencies as ModeFrequencies
from ._limit import eigenmode_solution as eigenmode_solution
from ._limit import local_reference as local_reference
from ._limit import mode_frequencies as mode_frequencies
from ._limit import standing_wave as standing_wave
from ._limit import verlet_frequency as verlet_frequency
from ._limit import wave_vector as wave_vector
from ._material import Material as Material
from ._model import Model as Model
from ._potentials import AbstractPotential as AbstractPotential
from ._potentials import Arctan as Arctan
from ._potentials import Exponential as Exponential
from ._potentials import Rational as Rational
from ._sharding import simulate_decomposed as simulate_decomposed
from ._sweep import MemoryEstimate as MemoryEstimate
from ._sweep import horizon_sweep as horizon_sweep
from ._sweep import pair_sweep as pair_sweep
from ._sweep import parameter_sweep as parameter_sweep
from ._sweep import stack_models as stack_models
from ._sweep import sweep as sweep
from ._sweep import sweep_memory as sweep_memory
from ._verlet import SweepResult as SweepResult

__version__ = "0.1.0"
