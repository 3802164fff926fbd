"""Batches of runs: sweeps over horizons, parameters and pairs (a ``vmap`` of one solve), sharding, domain decomposition,
runs of several processes (``python -m peridax.batch``)."""

from ._families import horizon_sweep as horizon_sweep
from ._families import pair_sweep as pair_sweep
from ._families import parameter_sweep as parameter_sweep
from ._launch import initialize as initialize
from ._launch import launch as launch
from ._memory import MemoryEstimate as MemoryEstimate
from ._memory import auto_chunk as auto_chunk
from ._memory import sweep_memory as sweep_memory
from ._sharding import gather as gather
from ._sharding import simulate_decomposed as simulate_decomposed
from ._sweep import compiled_memory as compiled_memory
from ._sweep import run_stacked as run_stacked
from ._sweep import stable_steps as stable_steps
from ._sweep import stack_models as stack_models
from ._sweep import sweep as sweep
