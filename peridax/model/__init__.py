"""The model: potentials ``f``, influence functions ``J``, the material, the grid, the stencil and its quadratures, the bond layer (padding, masks, shifted slices, the one loop over bonds), the discrete :class:`Model` with its pure :func:`energy` and :func:`force`, and the irreversible (history) variant.

Everything above this layer (integrate, batch, fracture, calibration, ...) reads the model through the names here.
"""

from ._bonds import Bonds as Bonds
from ._bonds import group_size as group_size
from ._bonds import offsets_per_pass as offsets_per_pass
from ._bonds import unit_index as unit_index
from ._grid import BOUNDARIES as BOUNDARIES
from ._grid import MIN_NODES as MIN_NODES
from ._grid import Grid as Grid
from ._influence import INFLUENCES as INFLUENCES
from ._influence import AbstractInfluence as AbstractInfluence
from ._influence import Bernstein as Bernstein
from ._influence import Constant as Constant
from ._influence import Linear as Linear
from ._influence import Polynomial as Polynomial
from ._irreversible import bond_dissipation as bond_dissipation
from ._irreversible import bond_history as bond_history
from ._irreversible import bond_stretches as bond_stretches
from ._irreversible import dissipated as dissipated
from ._irreversible import energy as irreversible_energy
from ._irreversible import force as irreversible_force
from ._irreversible import update_history as update_history
from ._material import Material as Material
from ._memory import available_memory as available_memory
from ._memory import check_memory as check_memory
from ._memory import check_model_memory as check_model_memory
from ._memory import check_run_memory as check_run_memory
from ._memory import device_memory as device_memory
from ._memory import host_memory as host_memory
from ._memory import model_memory as model_memory
from ._memory import run_memory as run_memory
from ._memory import size_text as size_text
from ._model import Model as Model
from ._model import Polyline as Polyline
from ._model import cast_floating as cast_floating
from ._model import energy as energy
from ._model import force as force
from ._potentials import POTENTIALS as POTENTIALS
from ._potentials import AbstractPotential as AbstractPotential
from ._potentials import Arctan as Arctan
from ._potentials import Exponential as Exponential
from ._potentials import Rational as Rational
from ._segments import body_problem as body_problem
from ._segments import polyline as polyline
from ._segments import polyline_problem as polyline_problem
from ._segments import polylines as polylines
from ._segments import vertex_problem as vertex_problem
from ._stencil import QUADRATURES as QUADRATURES
from ._stencil import build_stencil as build_stencil

__all__ = [
    "AbstractInfluence",
    "AbstractPotential",
    "Arctan",
    "BOUNDARIES",
    "Bernstein",
    "Bonds",
    "Constant",
    "Exponential",
    "Grid",
    "INFLUENCES",
    "Linear",
    "MIN_NODES",
    "Material",
    "Model",
    "POTENTIALS",
    "Polyline",
    "Polynomial",
    "QUADRATURES",
    "Rational",
    "available_memory",
    "body_problem",
    "bond_dissipation",
    "bond_history",
    "bond_stretches",
    "build_stencil",
    "cast_floating",
    "check_memory",
    "check_model_memory",
    "check_run_memory",
    "device_memory",
    "dissipated",
    "energy",
    "force",
    "group_size",
    "host_memory",
    "irreversible_energy",
    "irreversible_force",
    "model_memory",
    "offsets_per_pass",
    "polyline",
    "polyline_problem",
    "polylines",
    "run_memory",
    "size_text",
    "unit_index",
    "update_history",
    "vertex_problem",
]
