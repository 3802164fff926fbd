"""Time integration: one velocity-Verlet stepper (``init``/``step`` over a force term) and its wrappers.

:func:`simulate` runs one model; :func:`simulate_chunks` runs it chunk by chunk (the command
line's kill-safe runs); the sweeps of :mod:`peridax.batch` are a ``vmap`` of the same solve. How
derivatives go through a run is an adjoint object (:class:`AutodiffAdjoint`, :class:`SymmetricAdjoint`,
:class:`ReversibleAdjoint`, :class:`FusedAdjoint`), each refusing the runs and modes it cannot serve.
"""

from ..model import offsets_per_pass as offsets_per_pass  # a compile option of the steps' stencil sums
from ._adjoints import AbstractAdjoint as AbstractAdjoint
from ._adjoints import AutodiffAdjoint as AutodiffAdjoint
from ._adjoints import FusedAdjoint as FusedAdjoint
from ._adjoints import ReversibleAdjoint as ReversibleAdjoint
from ._adjoints import SymmetricAdjoint as SymmetricAdjoint
from ._chunks import simulate_chunks as simulate_chunks
from ._simulate import ADJOINTS as ADJOINTS
from ._simulate import MAX_ENERGY_RESIDUAL as MAX_ENERGY_RESIDUAL
from ._simulate import RunOptions as RunOptions
from ._simulate import prepare as prepare
from ._simulate import simulate as simulate
from ._simulate import solve_model as solve_model
from ._simulate import stable_time_step as stable_time_step
from ._solution import CHECKS as CHECKS
from ._solution import RunError as RunError
from ._solution import Solution as Solution
from ._solution import report as report
from ._stepper import FIELDS_PER_SAVE as FIELDS_PER_SAVE
from ._stepper import Health as Health
from ._stepper import Limits as Limits
from ._stepper import Rigid as Rigid
from ._stepper import Save as Save
from ._stepper import Stepper as Stepper
from ._stepper import check_save as check_save
from ._stepper import solve as solve
from ._terms import FieldTerm as FieldTerm
