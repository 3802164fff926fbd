"""The memory of one compiled run, and its refusal before anything is allocated.

XLA's buffer assignment of ``simulate`` on the CPU (``compiled.memory_analysis()``,
``benchmarks/large_grid.py``) holds, in fields of ``N = nx ny`` values: the arguments
``u0, v0`` (2), about 7 temporaries (the loop's carry, the kept ``u, v``, the padded field
and the force: the stencil sum loops over groups of offsets, so this does not grow with
``K``), the saved fields (the output) and about half as much again (the scan's stacked
buffer of ``u``): 13.0 fields for one save of ``u, v`` after the initial one, 71.0 for 20
(256^2, float32 and float64; the estimate below says 15 and 72).
"""

from __future__ import annotations

import jax

from ..model import Grid, host_memory

# fields of N values a run holds besides its saves: u0, v0 and XLA's temporaries (measured)
RUN_FIELDS = 9


def run_memory(grid: Grid, itemsize: int, n_saves: int, fields_per_save: int) -> int:
    """Bytes of one run with ``n_saves + 1`` saves: ``(RUN_FIELDS + 1.5 (n_saves + 1) fields_per_save) N itemsize``.

    Args:
        grid: the run's grid (``N = nx ny`` nodes).
        itemsize: bytes per value (4 for float32, 8 for float64).
        n_saves: saves after the initial one (``steps / save_every``).
        fields_per_save: fields of ``N`` values each save keeps (2 for ``u, v``).
    """
    nx, ny = grid.shape
    return (2 * RUN_FIELDS + 3 * (n_saves + 1) * fields_per_save) * nx * ny * itemsize // 2


def device_memory() -> tuple[int | None, str]:
    """The default device's memory limit if it reports one, else this machine's physical memory; and its name."""
    device = jax.local_devices()[0]
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]), f"{device.device_kind}'s memory"
    return host_memory("MemTotal"), "this machine's memory"


def check_run_memory(grid: Grid, itemsize: int, n_saves: int, fields_per_save: int, memory: int | None = None) -> None:
    """Refuse a run whose :func:`run_memory` exceeds ``memory`` (default: :func:`device_memory`), naming both."""
    memory, where = (memory, "the memory given") if memory is not None else device_memory()
    need = run_memory(grid, itemsize, n_saves, fields_per_save)
    if memory is not None and need > memory:
        state = 2 * grid.shape[0] * grid.shape[1] * itemsize
        raise ValueError(
            f"a run on grid shape {grid.shape} with {n_saves + 1} saves of {fields_per_save} field(s) needs about "
            f"{need / 2**30:.4g} GiB (the state u, v is {state / 2**30:.4g} GiB), more than {where} "
            f"{memory / 2**30:.4g} GiB; use a larger save_every, fewer fields per save, or a coarser grid"
        )
