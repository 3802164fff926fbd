"""Time integration: one velocity-Verlet stepper (``init``/``step`` over a force term) and its wrappers.

:func:`simulate` runs one model; :func:`simulate_chunks` runs it chunk by chunk (the command
line's kill-safe runs); the sweeps of :mod:`peridax.batch` are a ``vmap`` of the same solve.
"""

from .._bonds import offsets_per_pass as offsets_per_pass
from ._chunks import simulate_chunks as simulate_chunks
from ._simulate import ADJOINTS as ADJOINTS
from ._simulate import MAX_ENERGY_RESIDUAL as MAX_ENERGY_RESIDUAL
from ._simulate import simulate as simulate
from ._solution import CHECKS as CHECKS
from ._solution import RunError as RunError
from ._solution import Solution as Solution
from ._stepper import Stepper as Stepper
from ._stepper import solve as solve
