"""peridax: differentiable nonlinear peridynamics for dynamic brittle fracture in antiplane shear.

The top level holds the contract: potentials and influence functions, :class:`Material`,
:class:`Grid`, :class:`Model` with the pure :func:`energy` and :func:`force`, :func:`simulate`
and its :class:`Solution`, :func:`calibrate`, the fracture diagnostics users call, and
:func:`horizon_sweep`. Everything else lives in the subpackages: ``peridax.integrate``,
``peridax.batch``, ``peridax.fracture``, ``peridax.calibration``, ``peridax.limit``, and the
application layer ``peridax.scene``, ``peridax.io``, ``peridax.plots``, ``peridax.cli``.
"""

import importlib as _importlib
import warnings as _warnings

from . import _startup as _startup  # first: a Ctrl-C while the command line imports jax exits cleanly
from . import batch as batch
from . import calibration as calibration
from . import fracture as fracture
from . import integrate as integrate
from . import io as io
from . import limit as limit
from . import materials as materials
from . import scene as scene
from ._compile import compiler_options as compiler_options
from ._grid import Grid as Grid
from ._influence import AbstractInfluence as AbstractInfluence
from ._influence import Bernstein as Bernstein
from ._influence import Constant as Constant
from ._influence import Linear as Linear
from ._influence import Polynomial as Polynomial
from ._material import Material as Material
from ._model import Model as Model
from ._model import energy as energy
from ._model import force as force
from ._potentials import AbstractPotential as AbstractPotential
from ._potentials import Arctan as Arctan
from ._potentials import Exponential as Exponential
from ._potentials import Rational as Rational
from ._version import __version__ as __version__
from .batch import horizon_sweep as horizon_sweep
from .calibration import calibrate as calibrate
from .fracture import crack_length as crack_length
from .fracture import crack_set as crack_set
from .fracture import damage as damage
from .fracture import lefm_energy as lefm_energy
from .fracture import nucleation as nucleation
from .fracture import unstable_neighborhoods as unstable_neighborhoods
from .integrate import RunError as RunError
from .integrate import Solution as Solution
from .integrate import simulate as simulate

# Names that were top level before the subpackages: they resolve, with a DeprecationWarning,
# for one release ("old name": "module.new_name").
_MOVED = {
    "simulate_chunks": "integrate.simulate_chunks",
    "CHECKS": "integrate.CHECKS",
    "SweepResult": "integrate.Solution",
    "simulate_decomposed": "batch.simulate_decomposed",
    "MemoryEstimate": "batch.MemoryEstimate",
    "pair_sweep": "batch.pair_sweep",
    "parameter_sweep": "batch.parameter_sweep",
    "stack_models": "batch.stack_models",
    "sweep": "batch.sweep",
    "sweep_memory": "batch.sweep_memory",
    "Calibration": "calibration.Calibration",
    "Constants": "calibration.Constants",
    "constants": "calibration.constants",
    "shear_strength": "calibration.shear_strength",
    "shear_stress": "calibration.shear_stress",
    "Identifiability": "calibration.Identifiability",
    "arrival_time": "calibration.arrival_time",
    "calibrate_by_arrival": "calibration.calibrate_by_arrival",
    "crack_opening": "fracture.crack_opening",
    "opened_crack_energy": "fracture.opened_crack_energy",
    "periodic_step": "fracture.periodic_step",
    "crack_tips": "fracture.crack_tips",
    "CrackSet": "fracture.CrackSet",
    "crack_history": "fracture.crack_history",
    "track_tips": "fracture.track_tips",
    "crack_path_length": "fracture.crack_path_length",
    "mode_iii_crack_field": "fracture.mode_iii_crack_field",
    "bond_elongation": "fracture.bond_elongation",
    "critical_bonds": "fracture.critical_bonds",
    "critical_count": "fracture.critical_count",
    "critical_stretch": "fracture.bond_critical_stretch",
    "Nucleation": "fracture.Nucleation",
    "unstable_area": "fracture.unstable_area",
    "mode_iii_edge_crack": "fracture.mode_iii_edge_crack",
    "nucleation_plate": "fracture.nucleation_plate",
    "nucleation_report": "fracture.nucleation_report",
    "track_crack": "fracture.track_crack",
    "bond_history": "fracture.bond_history",
    "convergence_study": "limit.convergence_study",
    "ConvergenceStudy": "limit.ConvergenceStudy",
    "eigenmode_solution": "limit.eigenmode_solution",
    "local_reference": "limit.local_reference",
    "LocalModel": "limit.LocalModel",
    "mode_frequencies": "limit.mode_frequencies",
    "ModeFrequencies": "limit.ModeFrequencies",
    "standing_wave": "limit.standing_wave",
    "verlet_frequency": "limit.verlet_frequency",
    "wave_vector": "limit.wave_vector",
    "build_scene": "scene.build",
    "load_scene": "scene.load",
    "SceneError": "scene.SceneError",
}


def __getattr__(name: str):
    if name not in _MOVED:
        raise AttributeError(f"module 'peridax' has no attribute {name!r}")
    module, _, attribute = _MOVED[name].rpartition(".")
    _warnings.warn(
        f"peridax.{name} moved to peridax.{_MOVED[name]}; the top-level name goes in the next release",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(_importlib.import_module(f"peridax.{module}"), attribute)
