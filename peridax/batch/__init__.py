"""Batches of runs: sweeps over horizons, parameters and pairs (a ``vmap`` of one solve), sharding, domain decomposition,
runs of several processes (``python -m peridax.batch``)."""

from ._launch import initialize as initialize
from ._launch import launch as launch
from ._sharding import gather as gather
from ._sharding import simulate_decomposed as simulate_decomposed
from ._sweep import MemoryEstimate as MemoryEstimate
from ._sweep import horizon_sweep as horizon_sweep
from ._sweep import pair_sweep as pair_sweep
from ._sweep import parameter_sweep as parameter_sweep
from ._sweep import stack_models as stack_models
from ._sweep import sweep as sweep
from ._sweep import sweep_memory as sweep_memory
