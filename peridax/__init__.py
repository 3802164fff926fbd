"""peridax: differentiable nonlinear peridynamics for dynamic brittle fracture in antiplane shear.

The top level holds the contract: potentials and influence functions, :class:`Material`,
:class:`Grid`, :class:`Model` with the pure :func:`energy` and :func:`force`, :func:`simulate`
and its :class:`Solution`, :func:`calibrate`, the fracture diagnostics users call, and
:func:`horizon_sweep`. Everything else lives in the subpackages.

Layers, bottom to top; a module imports only its own layer and the layers below it, and
another package only through its face ``peridax.<package>`` (``tests/test_layout.py`` checks
the import graph):

1. core: ``_checks``, ``_units``, ``_compile``, ``_version``, ``_moved`` (nothing of peridax above);
2. ``peridax.model``: potentials, influence functions, material, grid, stencil, the bond layer, the model;
3. ``peridax.integrate``: the stepper, ``simulate``, chunks, adjoints;
4. ``peridax.batch``: sweeps, stacked models, sharding, domain decomposition, the launcher;
5. ``peridax.fracture``: diagnostics that read a state or a run;
6. ``peridax.calibration`` (and ``peridax.materials``): forward maps, targets, fits;
7. ``peridax.limit``: the local reference, exact modes, convergence studies;
8. ``peridax.scene``: one Scene model, TOML in and out, scene files read;
9. ``peridax.experiments``: the fracture experiments built on scenes;
10. ``peridax.advise``: the settings advisor (scenes, pilot runs);
11. ``peridax.io``: results, checkpoints, locks (the only writer of files);
12. ``peridax.plots``, then 13. ``peridax.cli`` (with ``_startup``, the command line's start-up:
    the help and version answered, and Ctrl-C handled, before jax is imported); this top level may import any of them.
"""

from typing import NoReturn as _NoReturn

from . import _moved as _moved
from . import _startup as _startup  # first: a Ctrl-C while the command line imports jax exits cleanly
from . import advise as advise
from . import batch as batch
from . import calibration as calibration
from . import experiments as experiments
from . import fracture as fracture
from . import integrate as integrate
from . import io as io
from . import limit as limit
from . import materials as materials
from . import model as model
from . import scene as scene
from ._compile import compiler_options as compiler_options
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
from .model import AbstractInfluence as AbstractInfluence
from .model import AbstractPotential as AbstractPotential
from .model import Arctan as Arctan
from .model import Bernstein as Bernstein
from .model import Constant as Constant
from .model import Exponential as Exponential
from .model import Grid as Grid
from .model import Linear as Linear
from .model import Material as Material
from .model import Model as Model
from .model import Polynomial as Polynomial
from .model import Rational as Rational
from .model import energy as energy
from .model import force as force

__all__ = [
    "AbstractInfluence",
    "AbstractPotential",
    "Arctan",
    "Bernstein",
    "Constant",
    "Exponential",
    "Grid",
    "Linear",
    "Material",
    "Model",
    "Polynomial",
    "Rational",
    "RunError",
    "Solution",
    "calibrate",
    "compiler_options",
    "crack_length",
    "crack_set",
    "damage",
    "energy",
    "force",
    "horizon_sweep",
    "lefm_energy",
    "nucleation",
    "simulate",
    "unstable_neighborhoods",
]


def __getattr__(name: str) -> _NoReturn:
    raise _moved.missing(__name__, name)
