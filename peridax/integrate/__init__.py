"""Time integration: one velocity-Verlet stepper (``init``/``step`` over a force term) and its wrappers.

:func:`simulate` runs one model; :func:`simulate_chunks` runs it chunk by chunk (the command
line's kill-safe runs); the sweeps of :mod:`peridax.batch` are a ``vmap`` of the same solve. How
derivatives go through a run is an adjoint object (:class:`AutodiffAdjoint`, :class:`SymmetricAdjoint`,
:class:`ReversibleAdjoint`, :class:`FusedAdjoint`), each refusing the runs and modes it cannot serve.
"""

from ._adjoints import AbstractAdjoint as AbstractAdjoint
from ._adjoints import AutodiffAdjoint as AutodiffAdjoint
from ._adjoints import FusedAdjoint as FusedAdjoint
from ._adjoints import ReversibleAdjoint as ReversibleAdjoint
from ._adjoints import SymmetricAdjoint as SymmetricAdjoint
from ._chunks import simulate_chunks as simulate_chunks
from ._simulate import ADJOINTS as ADJOINTS
from ._simulate import MAX_ENERGY_RESIDUAL as MAX_ENERGY_RESIDUAL
from ._simulate import simulate as simulate
from ._solution import CHECKS as CHECKS
from ._solution import RunError as RunError
from ._solution import Solution as Solution
from ._stepper import Stepper as Stepper
from ._stepper import solve as solve
