r"""Runs past one process: a launcher of ``N`` processes and each process's ``jax.distributed`` set-up.

Every process runs the same script (SPMD). :func:`initialize` joins the process to the
others through a coordinator (process 0 serves it at ``coordinator_address``) with
``jax.distributed.initialize``; from then on ``jax.devices()`` lists the devices of every
process, and :func:`peridax.batch.simulate_decomposed` and the sharded sweeps use them
like local ones. On CPU the processes exchange halos and reductions through Gloo
(``jax_cpu_collectives_implementation``), on GPUs through NCCL.

One host, ``N`` local processes (each with one CPU device, or ``--devices-per-process``)::

    python -m peridax.batch --processes 2 -- script.py ARGS

Several hosts: the same command on each, with the coordinator's address and each host's
first process id (here 2 hosts of 2 processes)::

    host0$ python -m peridax.batch --processes 2 --num-processes 4 --first-process-id 0 \
               --coordinator host0:12355 -- script.py ARGS
    host1$ python -m peridax.batch --processes 2 --num-processes 4 --first-process-id 2 \
               --coordinator host0:12355 -- script.py ARGS

A child learns its place from ``PERIDAX_COORDINATOR_ADDRESS``, ``PERIDAX_NUM_PROCESSES`` and
``PERIDAX_PROCESS_ID``; the launcher calls :func:`initialize` in it before the script runs.

The local processes are bound to disjoint blocks of this host's cores (``--bind cores``, the
default; ``PERIDAX_CPUS`` carries a child's list, :func:`core_blocks`), as MPI launchers bind
ranks: XLA sizes each process's thread pool to the cores it may use, so unbound processes
would each start a pool for the whole host and contend for it. ``--bind none`` leaves them free.
"""

from __future__ import annotations

import argparse
import os
import runpy
import socket
import subprocess
import sys
import time
from collections.abc import Sequence

import numpy as np

from .. import _checks

ENV_ADDRESS = "PERIDAX_COORDINATOR_ADDRESS"
ENV_PROCESSES = "PERIDAX_NUM_PROCESSES"
ENV_PROCESS_ID = "PERIDAX_PROCESS_ID"
ENV_CPUS = "PERIDAX_CPUS"
BINDS = ("cores", "none")
COLLECTIVES = ("gloo", "mpi")


def initialize(
    coordinator_address: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    timeout: float = 60.0,
    collectives: str = "gloo",
) -> None:
    """Join this process to the ``num_processes`` of one run (``jax.distributed.initialize``), before any JAX work.

    Checked before anything is compiled: the three arguments are given (or set in the
    ``PERIDAX_*`` environment), ``0 <= process_id < num_processes``, the coordinator
    ``host:port`` is reachable (process 0: its port is free to serve on) within ``timeout``,
    and, once joined, that every process was started with the same ``num_processes``.

    Args:
        coordinator_address: ``"host:port"`` of process 0's coordinator.
        num_processes: the number of processes of the run, >= 1.
        process_id: this process's index, ``0 <= process_id < num_processes``.
        timeout: seconds to wait for the coordinator and for every process to join.
        collectives: the CPU collectives, ``"gloo"`` (default) or ``"mpi"``.
    """
    address, n, pid = _settings(coordinator_address, num_processes, process_id)
    if not timeout > 0:
        raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
    if collectives not in COLLECTIVES:
        raise ValueError(f"collectives must be one of {COLLECTIVES}, got {collectives!r}")
    import jax

    once = "peridax.batch.initialize must be called once, before any other JAX call of the process"
    if jax.distributed.is_initialized():
        raise RuntimeError(once)
    _check_coordinator(address, pid, timeout)
    jax.config.update("jax_cpu_collectives_implementation", collectives)
    try:
        jax.distributed.initialize(address, n, pid, initialization_timeout=max(1, round(timeout)))
    except RuntimeError as why:
        if "must be called before any JAX calls" in str(why):  # jax's own check: a backend exists already
            raise RuntimeError(once) from why
        raise _join_error(address, n, pid, timeout, why) from why
    except Exception as why:  # jax raises its runtime's errors (deadline exceeded, connection refused)
        raise _join_error(address, n, pid, timeout, why) from why
    _check_agreement(n, pid)


def _join_error(address: str, n: int, pid: int, timeout: float, why: Exception) -> RuntimeError:
    return RuntimeError(
        f"process {pid} of num_processes = {n} could not join the coordinator at {address} within {timeout} s "
        f"(were all {n} processes started, with the same num_processes?): {why}"
    )


def _settings(address, n, pid) -> tuple[str, int, int]:
    """The coordinator address, process count and id, from the arguments or the environment, validated."""
    address = address if address is not None else os.environ.get(ENV_ADDRESS)
    n = n if n is not None else _env_int(ENV_PROCESSES)
    pid = pid if pid is not None else _env_int(ENV_PROCESS_ID)
    for name, value, env in (("coordinator_address", address, ENV_ADDRESS), ("num_processes", n, ENV_PROCESSES)):
        if value is None:
            raise ValueError(f"{name} is missing: pass it or set {env} (the launcher sets it)")
    if pid is None:
        raise ValueError(f"process_id is missing: pass it or set {ENV_PROCESS_ID} (the launcher sets it)")
    for name, value in (("num_processes", n), ("process_id", pid)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{name} must be an int, got {value!r}")
    if n < 1:
        raise ValueError(f"num_processes must be >= 1, got {n}")
    if not 0 <= pid < n:
        raise ValueError(f"process_id must be in [0, {n - 1}] for num_processes = {n}, got {pid}")
    split_address(address)
    return address, n, pid


def _env_int(name: str) -> int | None:
    value = os.environ.get(name)
    if value is None:
        return None
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None


def split_address(address) -> tuple[str, int]:
    """``"host:port"`` (``"[::1]:port"`` for IPv6) as ``(host, port)``, checked: ``1 <= port <= 65535``."""
    if not isinstance(address, str) or ":" not in address:
        raise ValueError(f"coordinator_address must be 'host:port', got {address!r}")
    host, port = address.rsplit(":", 1)
    if not port.isdigit() or not 1 <= int(port) <= 65535 or not host.strip("[]"):
        raise ValueError(f"coordinator_address must be 'host:port' with a port in [1, 65535], got {address!r}")
    return host.strip("[]"), int(port)


def _check_coordinator(address: str, pid: int, timeout: float) -> None:
    """Process 0: the coordinator's port is free here; the others: it accepts connections within ``timeout``."""
    host, port = split_address(address)
    if pid == 0:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            try:
                s.bind(("", port))
            except OSError as why:
                raise ValueError(f"coordinator_address {address}: process 0 cannot serve on port {port} ({why})") from None
        return
    deadline = time.monotonic() + timeout
    while True:
        try:
            socket.create_connection((host, port), timeout=min(2.0, timeout)).close()
            return
        except OSError as why:
            if time.monotonic() > deadline:
                raise ValueError(
                    f"coordinator_address {address} is unreachable from process {pid} after {timeout} s ({why}); "
                    "start process 0 there, or fix the address"
                ) from None
            time.sleep(0.2)


def _check_agreement(n: int, pid: int) -> None:
    """Every process shares its ``num_processes`` (the coordinator's count wins silently else) and each checks all agree.

    An all-gather over the coordinator's run: every joined process takes part before any raises,
    so none waits on one that left.
    """
    import jax
    from jax.experimental import multihost_utils

    counts = dict(enumerate(int(c) for c in np.asarray(multihost_utils.process_allgather(np.int32(n)))))
    if jax.process_count() != n:
        raise ValueError(
            f"num_processes = {n} on process {pid}, but the coordinator's run has {jax.process_count()} processes; "
            "start every process with the same num_processes"
        )
    if set(counts.values()) != {n}:
        raise ValueError(
            f"the processes disagree on num_processes (by process id: {counts}; num_processes = {n} on process {pid}); "
            "start every process with the same num_processes"
        )


def launch(
    command: Sequence[str],
    processes: int,
    *,
    num_processes: int | None = None,
    first_process_id: int = 0,
    coordinator_address: str | None = None,
    devices_per_process: int = 1,
    timeout: float = 600.0,
    bind: str = "cores",
) -> int:
    """Start ``processes`` copies of ``command`` on this host as processes of one run; wait; their exit status.

    Ids ``first_process_id .. first_process_id + processes - 1`` of ``num_processes`` (default
    ``processes``: one host). Each child gets ``devices_per_process`` CPU devices
    (``--xla_force_host_platform_device_count``) and calls :func:`initialize` before running
    ``command`` (a ``.py`` script, run as ``__main__``, with its arguments). When one child fails
    or ``timeout`` (s) passes, the others are stopped (they would wait for it at the next exchange).
    ``bind="cores"`` runs child ``i`` on ``core_blocks(processes, cores)[i]`` of the cores this
    process may use (where the OS lets a process choose its cores, as Linux does); ``"none"``
    leaves every child on all of them.

    Returns:
        0 when every child exited with 0; else the first failing child's status (124 on timeout).
    """
    command = list(command)
    n = processes if num_processes is None else num_processes
    address = _launch_checks(command, processes, n, first_process_id, coordinator_address, devices_per_process, timeout, bind)
    binds = bind == "cores" and hasattr(os, "sched_getaffinity")
    blocks = core_blocks(processes, sorted(os.sched_getaffinity(0))) if binds else [None] * processes
    children = [
        subprocess.Popen(
            [sys.executable, "-m", "peridax.batch", "--child", "--timeout", str(timeout), "--", *command],
            env=_child_env(address, n, first_process_id + i, devices_per_process, blocks[i]),
        )
        for i in range(processes)
    ]
    return _wait(children, timeout)


def core_blocks(processes: int, cores: Sequence[int]) -> list[list[int]]:
    """The cores of each of ``processes`` local processes: ``cores`` cut into contiguous blocks.

    Block sizes differ by one at most (the first ``len(cores) % processes`` blocks are the larger);
    with more processes than cores, one core each, in turn (process ``i`` on ``cores[i % len(cores)]``).
    """
    cores = list(cores)
    if processes >= len(cores):
        return [[cores[i % len(cores)]] for i in range(processes)]
    size, larger = divmod(len(cores), processes)
    starts = [i * size + min(i, larger) for i in range(processes + 1)]
    return [cores[starts[i] : starts[i + 1]] for i in range(processes)]


def _launch_checks(command, processes, n, first, address, devices, timeout, bind) -> str:
    """Every launcher argument checked before a process starts; the coordinator address to use."""
    _checks.choice("bind", bind, BINDS)
    if not command or not str(command[0]).endswith(".py"):
        raise ValueError(f"command must start with a .py script, got {command!r}")
    for name, value, low in (("processes", processes, 1), ("num_processes", n, 1), ("first_process_id", first, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ValueError(f"devices_per_process must be an int >= 1, got {devices!r}")
    if first + processes > n:
        raise ValueError(
            f"process ids {first}..{first + processes - 1} do not fit num_processes = {n}: "
            f"first_process_id + processes must be <= num_processes"
        )
    if not timeout > 0:
        raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
    if address is None:
        if processes != n:
            raise ValueError(
                f"coordinator_address is missing: {processes} of num_processes = {n} processes start here, "
                "so the others need the coordinator's 'host:port' (process 0's host)"
            )
        return f"127.0.0.1:{free_port()}"
    split_address(address)
    return address


def free_port() -> int:
    """A TCP port of this host that is free now (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _child_env(address: str, n: int, pid: int, devices: int, cores: list[int] | None) -> dict:
    env = dict(os.environ, **{ENV_ADDRESS: address, ENV_PROCESSES: str(n), ENV_PROCESS_ID: str(pid)})
    env.pop(ENV_CPUS, None)
    if cores is not None:
        env[ENV_CPUS] = ",".join(map(str, cores))
    flags = [f for f in env.get("XLA_FLAGS", "").split() if not f.startswith("--xla_force_host_platform_device_count")]
    env["XLA_FLAGS"] = " ".join([*flags, f"--xla_force_host_platform_device_count={devices}"])
    return env


def _wait(children: list, timeout: float) -> int:
    """Wait for every child; on the first failure or at ``timeout``, stop the rest. The run's exit status."""
    deadline, status = time.monotonic() + timeout, 0
    while any(c.poll() is None for c in children):
        failed = [c.returncode for c in children if c.returncode not in (None, 0)]
        late = time.monotonic() > deadline
        if failed or late:
            status = failed[0] if failed else 124
            if late:
                print(f"peridax launch: stopped after {timeout} s", file=sys.stderr)
            _stop(children)
            return status
        time.sleep(0.05)
    return next((c.returncode for c in children if c.returncode != 0), 0)


def _stop(children: list, grace: float = 10.0) -> None:
    """Terminate the children still running; kill those that have not exited ``grace`` s later."""
    for c in children:
        if c.poll() is None:
            c.terminate()
    for c in children:
        try:
            c.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()


def _child(command: list[str], timeout: float) -> None:
    """In a child: bind it to its cores, join the run (waiting up to ``timeout`` s for the others), run the script.

    The binding comes before JAX starts its CPU backend (in :func:`initialize`), which sizes its
    thread pool to the cores the process may use.
    """
    cores = os.environ.get(ENV_CPUS)
    if cores:
        os.sched_setaffinity(0, {int(c) for c in cores.split(",")})
    initialize(timeout=timeout)
    sys.argv = command
    sys.path.insert(0, os.path.dirname(os.path.abspath(command[0])))
    runpy.run_path(command[0], run_name="__main__")


def main(argv: Sequence[str] | None = None) -> int:
    """The launcher's command line (see the module doc)."""
    p = argparse.ArgumentParser(prog="python -m peridax.batch", description=__doc__.splitlines()[0])
    p.add_argument("--processes", type=int, default=1, help="processes to start on this host")
    p.add_argument("--num-processes", type=int, help="processes of the run on all hosts (default: --processes)")
    p.add_argument("--first-process-id", type=int, default=0, help="id of this host's first process")
    p.add_argument("--coordinator", help="process 0's host:port (default: a free port on this host)")
    p.add_argument("--devices-per-process", type=int, default=1, help="CPU devices of each process")
    p.add_argument("--timeout", type=float, default=600.0, help="seconds before every process is stopped")
    p.add_argument("--bind", choices=BINDS, default="cores", help="cores: each local process on its own block of cores (default)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- script.py ARGS")
    args = p.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if args.child:
        _child(command, args.timeout)
        return 0
    try:
        return launch(
            command,
            args.processes,
            num_processes=args.num_processes,
            first_process_id=args.first_process_id,
            coordinator_address=args.coordinator,
            devices_per_process=args.devices_per_process,
            timeout=args.timeout,
            bind=args.bind,
        )
    except ValueError as why:
        print(f"peridax launch: {why}", file=sys.stderr)
        return 2
