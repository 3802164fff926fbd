r"""Memory estimates, and the one refusal of a job that would not fit, before anything is allocated.

One estimate per thing, in bytes, each with its check of the same style,
``check_<thing>_memory(<the estimate's arguments>, memory=None)`` (``memory``: bytes allowed;
``None``: what the machine or device has), all refusing through :func:`check_memory` with one message,
``"<what> needs about <need>, more than <where> <memory>; <remedy>"``:

* :func:`model_memory` / :func:`check_model_memory`: a :class:`peridax.Model`'s bond layer on a grid;
* :func:`run_memory` / :func:`check_run_memory`: one compiled run (``simulate``, a decomposed run);
* :func:`peridax.batch.sweep_memory` / ``check_sweep_memory``: a batch of runs per device (in the
  batch layer: it reads the save kinds and the chunking of sweeps).

Where the memory is: :func:`host_memory` (this machine's), :func:`device_memory` (the default
device's limit, else this machine's), :func:`available_memory` (what a device has free, else what
this machine has available). Sizes print in GiB from 1 GiB up, else in MiB (:func:`size_text`).
"""

from __future__ import annotations

import os

import jax

from ._grid import Grid

# float64 fields of the padded grid a model holds at once (u, v, force, padded field, temporaries).
MODEL_FIELDS = 8
# fields of N values a run holds besides its saves: u0, v0 and XLA's temporaries (measured, see run_memory)
RUN_FIELDS = 9


def host_memory(kind: str = "MemTotal") -> int | None:
    """The host's ``kind`` memory in bytes: ``"MemTotal"`` (physical) or ``"MemAvailable"``.

    From ``/proc/meminfo``, else ``os.sysconf`` (``SC_PHYS_PAGES`` / ``SC_AVPHYS_PAGES``); ``None`` if unknown.
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith(f"{kind}:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        pages = "SC_PHYS_PAGES" if kind == "MemTotal" else "SC_AVPHYS_PAGES"
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf(pages)
    except (AttributeError, ValueError, OSError):
        return None


def device_memory() -> tuple[int | None, str]:
    """The default device's memory limit if it reports one, else this machine's physical memory; and its name."""
    device = jax.local_devices()[0]
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]), f"{device.device_kind}'s memory"
    return host_memory("MemTotal"), "this machine's memory"


def available_memory(device) -> int | None:
    """Bytes a run may use on ``device``: its reported limit, else the host's available memory."""
    if getattr(device, "process_index", jax.process_index()) != jax.process_index():  # another host's device
        device = jax.local_devices(backend=device.platform)[0]  # one like it here (memory_stats is local only)
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    return host_memory("MemAvailable")


def size_text(nbytes: float) -> str:
    """``nbytes`` for a message: ``"1.5 GiB"`` from 1 GiB up, else ``"12.3 MiB"`` (4 significant digits)."""
    return f"{nbytes / 2**30:.4g} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.4g} MiB"


def check_memory(need: int, memory: int | None, *, what: str, where: str, remedy: str, detail: str = "") -> None:
    """Refuse ``what`` (raise ``ValueError``) when its estimate ``need`` exceeds ``memory`` bytes (``None``: unknown, allowed).

    The message: ``"{what} needs about {need}{detail}, more than {where} {memory}; {remedy}"``.
    """
    if memory is not None and need > memory:
        raise ValueError(f"{what} needs about {size_text(need)}{detail}, more than {where} {size_text(memory)}; {remedy}")


def model_memory(grid: Grid, count: int, pad: int, *, cut: bool) -> int:
    """Bytes a model on ``grid`` needs at least: ``MODEL_FIELDS`` float64 padded fields, 3 bool masks,
    and with a notch its ``(K, nx, ny)`` bool field plus float64 coordinates while cutting.

    ``count``: the stencil's offsets ``K``; ``pad``: the padding ``p`` (nodes); ``cut``: a notch is cut.
    ``P (8 MODEL_FIELDS + 3) + [cut] (K + 16) N`` with ``P = (nx + 2p)(ny + 2p)``, ``N = nx ny``.
    """
    nx, ny = grid.shape
    padded = (nx + 2 * pad) * (ny + 2 * pad)
    return padded * (8 * MODEL_FIELDS + 3) + (count * nx * ny + 16 * nx * ny if cut else 0)


def check_model_memory(grid: Grid, count: int, pad: int, *, cut: bool, memory: int | None = None) -> None:
    """Refuse, before allocating, a grid whose :func:`model_memory` exceeds ``memory`` (default: the machine's)."""
    check_memory(
        model_memory(grid, count, pad, cut=cut),
        host_memory("MemTotal") if memory is None else memory,
        what=f"grid shape {grid.shape} for a model with {count} offsets (pad {pad})",
        where="this machine's memory" if memory is None else "the memory given",
        remedy="use a coarser grid (fewer nodes)",
    )


def run_memory(grid: Grid, itemsize: int, n_saves: int, fields_per_save: int) -> int:
    """Bytes of one run with ``n_saves + 1`` saves: ``(RUN_FIELDS + 1.5 (n_saves + 1) fields_per_save) N itemsize``.

    XLA's buffer assignment of ``simulate`` on the CPU (``compiled.memory_analysis()``,
    ``benchmarks/large_grid.py``) holds, in fields of ``N = nx ny`` values: the arguments
    ``u0, v0`` (2), about 7 temporaries (the loop's carry, the kept ``u, v``, the padded field
    and the force: the stencil sum loops over groups of offsets, so this does not grow with
    ``K``), the saved fields (the output) and about half as much again (the scan's stacked
    buffer of ``u``): 13.0 fields for one save of ``u, v`` after the initial one, 71.0 for 20
    (256^2, float32 and float64; the estimate says 15 and 72).

    Args:
        grid: the run's grid (``N = nx ny`` nodes).
        itemsize: bytes per value (4 for float32, 8 for float64).
        n_saves: saves after the initial one (``steps / save_every``).
        fields_per_save: fields of ``N`` values each save keeps (2 for ``u, v``).
    """
    nx, ny = grid.shape
    return (2 * RUN_FIELDS + 3 * (n_saves + 1) * fields_per_save) * nx * ny * itemsize // 2


def check_run_memory(grid: Grid, itemsize: int, n_saves: int, fields_per_save: int, *, memory: int | None = None) -> None:
    """Refuse a run whose :func:`run_memory` exceeds ``memory`` (default: :func:`device_memory`), naming both."""
    memory, where = (memory, "the memory given") if memory is not None else device_memory()
    state = 2 * grid.shape[0] * grid.shape[1] * itemsize
    check_memory(
        run_memory(grid, itemsize, n_saves, fields_per_save),
        memory,
        what=f"a run on grid shape {grid.shape} with {n_saves + 1} saves of {fields_per_save} field(s)",
        detail=f" (the state u, v is {size_text(state)})",
        where=where,
        remedy="use a larger save_every, fewer fields per save, or a coarser grid",
    )
