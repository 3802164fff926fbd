"""Runs of several processes (``jax.distributed`` on CPU, Gloo): the launcher, and results equal to one process.

The launched run and its single-process reference (2 local CPU devices) run in fresh
interpreters side by side, each under a timeout, so that a hang fails the test (about 30 s of
CPU; the timeouts leave room for a machine shared by many jobs, where it took 3.5 min of wall time).
"""

import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from peridax.batch import _launch

pytestmark = pytest.mark.slow  # every test launches processes that import jax and compile
ROOT = Path(__file__).resolve().parents[1]

# the same scene in both runs: 32^2 periodic, a softening field, 20 steps, saves every 10
SCENE = textwrap.dedent(
    """
    import os, sys
    import jax
    from jax.experimental import multihost_utils
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np
    import peridax as pdx

    grid = pdx.Grid((32, 32), 1 / 32, "periodic")
    x = grid.coordinates()
    u0 = 0.05 * jnp.sin(2 * np.pi * x[..., 0]) * jnp.cos(2 * np.pi * x[..., 1]) \\
        + 0.03 * jnp.exp(-((x[..., 0] - 0.4) ** 2 + (x[..., 1] - 0.6) ** 2) / 0.01)
    v0 = jnp.zeros_like(u0)
    members = [pdx.Model(pdx.Material(pdx.Exponential(f, 5e-3), pdx.Constant(), horizon=2 / 32), grid)
               for f in (0.6, 0.8, 0.9, 1.0)]
    model = members[3]
    # one cut across the two slabs' boundary, one across the periodic seam
    notched = pdx.Model(model.material, grid, notch=[[[0.2, 0.5], [0.7, 0.55]], [[0.9, 0.3], [1.1, 0.35]]])
    dt = 0.5 * float(model.stable_time_step())
    run = dict(dt=dt, steps=20, save_every=10)
    out = {"processes": jax.process_count(), "devices": len(jax.devices())}
    """
)
# every process runs it; process 0 also runs the single-process simulate on its own device and writes
DISTRIBUTED = SCENE + textwrap.dedent(
    """
    out["split"] = pdx.batch.simulate_decomposed(model, u0, v0, **run).saved
    out["notched_split"] = pdx.batch.simulate_decomposed(notched, u0, v0, **run).saved
    sweep = pdx.batch.sweep(members, u0, v0, chunk=1, **run)  # throw=True: the health gathered, the fields not
    out["spread"] = not sweep.saved.is_fully_addressable
    out["sweep"] = pdx.batch.gather(sweep).saved
    try:  # a bound every member passes: the same error on every process
        pdx.batch.sweep(members, u0, v0, chunk=1, max_displacement=0.01, **run)
    except pdx.RunError as e:
        out["error"] = np.asarray(multihost_utils.process_allgather(np.frombuffer(str(e)[:200].ljust(200).encode(), np.uint8)))
    # the cores each process may use, gathered (the launcher binds each to its own block)
    cores = np.zeros(os.cpu_count(), bool)
    cores[sorted(os.sched_getaffinity(0))] = True
    out["cores"] = np.asarray(multihost_utils.process_allgather(cores))
    if jax.process_index() == 0:
        out["simulate"] = pdx.simulate(model, u0, v0, **run).saved
        out["notched_simulate"] = pdx.simulate(notched, u0, v0, **run).saved
        np.savez(sys.argv[1], **out)
    """
)
LOCAL = SCENE + textwrap.dedent(
    """
    out["split"] = pdx.batch.simulate_decomposed(model, u0, v0, devices=2, **run).saved
    out["notched_split"] = pdx.batch.simulate_decomposed(notched, u0, v0, devices=2, **run).saved
    out["sweep"] = pdx.batch.sweep(members, u0, v0, devices=1, chunk=1, **run).saved
    np.savez(sys.argv[1], **out)
    """
)


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PERIDAX_")}
    return dict(env, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT), **extra)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("distributed")
    (tmp / "distributed.py").write_text(DISTRIBUTED)
    (tmp / "local.py").write_text(LOCAL)
    launched = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "peridax.batch",
            "--processes",
            "2",
            "--timeout",
            "400",
            "--",
            str(tmp / "distributed.py"),
            str(tmp / "d.npz"),
        ],
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    local = subprocess.run(
        [sys.executable, str(tmp / "local.py"), str(tmp / "l.npz")],
        env=_env(
            XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()
        ),  # as the launcher's
        capture_output=True,
        text=True,
        timeout=420,
    )
    _, err = launched.communicate(timeout=420)
    assert launched.returncode == 0, err[-4000:]
    assert local.returncode == 0, local.stderr[-4000:]
    return np.load(tmp / "d.npz"), np.load(tmp / "l.npz")


def test_two_processes_see_each_others_devices(runs):
    distributed, local = runs
    assert int(distributed["processes"]) == 2 and int(distributed["devices"]) == 2
    assert int(local["processes"]) == 1 and int(local["devices"]) == 2


def test_sharded_sweep_raises_the_same_error_on_every_process(runs):
    distributed, _ = runs
    first, second = (bytes(e).decode() for e in distributed["error"])
    assert first == second and "member (0,): the run went bad at step" in first and "max_displacement" in first


def test_launched_processes_run_on_their_own_blocks_of_cores(runs):
    distributed, _ = runs
    mine = sorted(os.sched_getaffinity(0))  # the launcher's, as the test's children inherit them
    expected = _launch.core_blocks(2, mine)
    assert [list(np.flatnonzero(c)) for c in distributed["cores"]] == expected


@pytest.mark.parametrize(
    "processes, cores, blocks",
    [
        (2, [0, 1], [[0], [1]]),
        (1, [0, 1, 2], [[0, 1, 2]]),
        (3, list(range(8)), [[0, 1, 2], [3, 4, 5], [6, 7]]),
        (2, [4, 5, 6, 7], [[4, 5], [6, 7]]),
        (4, [0, 1], [[0], [1], [0], [1]]),
    ],
)
def test_core_blocks_cut_the_cores_in_turn(processes, cores, blocks):
    assert _launch.core_blocks(processes, cores) == blocks


def test_decomposed_run_of_two_processes_is_bitwise_the_two_device_run(runs):
    distributed, local = runs
    # the same program (slab kernel, halo exchange) on two devices: the processes only move the halos
    assert np.array_equal(distributed["split"], local["split"])
    scale = np.max(np.abs(distributed["simulate"]))
    assert scale > 0.01
    # against one device's simulate: the slab kernel is compiled for the slab's shape, so round-off at most
    assert np.max(np.abs(distributed["split"] - distributed["simulate"])) <= 1e-12 * scale


def test_notched_decomposed_run_of_two_processes_keeps_the_notch(runs):
    distributed, local = runs
    assert np.array_equal(distributed["notched_split"], local["notched_split"])  # the same program, as above
    reference, plain = distributed["notched_simulate"], distributed["simulate"]
    scale = np.max(np.abs(reference))
    assert np.max(np.abs(distributed["notched_split"] - reference)) <= 1e-12 * scale  # slab-shaped kernel: round-off
    assert np.max(np.abs(reference - plain)) > 1e-3 * scale  # the notch changes the run


def test_sharded_sweep_of_two_processes_equals_one_device(runs):
    distributed, local = runs
    assert bool(distributed["spread"])  # the sweep's fields were spread over the processes until gathered
    assert distributed["sweep"].shape == (4, 3, 32, 32)
    # chunk=1: each member runs the single-run arithmetic on whichever device holds it
    assert np.max(np.abs(distributed["sweep"] - local["sweep"])) <= 1e-15 * np.max(np.abs(local["sweep"]))


@pytest.mark.parametrize(
    "args, message",
    [
        ((None, 2, 0), "coordinator_address is missing"),
        (("127.0.0.1:1234", None, 0), "num_processes is missing"),
        (("127.0.0.1:1234", 2, None), "process_id is missing"),
        (("127.0.0.1:1234", 2, 2), "process_id must be in [0, 1] for num_processes = 2, got 2"),
        (("127.0.0.1:1234", 0, 0), "num_processes must be >= 1, got 0"),
        (("localhost", 2, 0), "coordinator_address must be 'host:port'"),
        (("localhost:99999", 2, 0), "a port in [1, 65535]"),
    ],
)
def test_initialize_refuses_bad_settings_before_touching_jax(args, message, monkeypatch):
    for name in (_launch.ENV_ADDRESS, _launch.ENV_PROCESSES, _launch.ENV_PROCESS_ID):
        monkeypatch.delenv(name, raising=False)
    with pytest.raises(ValueError) as info:
        _launch.initialize(*args)
    assert message in str(info.value)


def test_initialize_reads_a_bad_environment(monkeypatch):
    monkeypatch.setenv(_launch.ENV_PROCESSES, "two")
    with pytest.raises(ValueError, match="PERIDAX_NUM_PROCESSES must be an integer, got 'two'"):
        _launch.initialize("127.0.0.1:1234", None, 0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(processes=0), "processes must be an int >= 1, got 0"),
        (dict(processes=2, num_processes=1), "process ids 0..1 do not fit num_processes = 1"),
        (dict(processes=2, num_processes=4, first_process_id=3), "process ids 3..4 do not fit num_processes = 4"),
        (dict(processes=2, num_processes=4), "coordinator_address is missing: 2 of num_processes = 4"),
        (dict(processes=1, devices_per_process=0), "devices_per_process must be an int >= 1, got 0"),
        (dict(processes=2, bind="socket"), "bind must be one of 'cores', 'none'; got 'socket'"),
    ],
)
def test_launcher_refuses_inconsistent_counts_before_starting(kwargs, message, tmp_path):
    with pytest.raises(ValueError) as info:
        _launch.launch([str(tmp_path / "never_started.py")], **kwargs)
    assert message in str(info.value)


def test_launcher_command_line_says_what_is_wrong(capsys):
    assert _launch.main(["--processes", "3", "--num-processes", "2", "--", "x.py"]) == 2
    assert "do not fit num_processes = 2" in capsys.readouterr().err


def _initialize(address: str, n: int, pid: int, timeout: float) -> subprocess.Popen:
    code = f"from peridax.batch import initialize; initialize({address!r}, {n}, {pid}, timeout={timeout})"
    return subprocess.Popen([sys.executable, "-c", code], env=_env(), stderr=subprocess.PIPE, text=True)


# one fresh process (no JAX backend yet) tries both coordinators in turn: each check raises before JAX is touched
_TWO_COORDINATORS = """
import sys
from peridax.batch import initialize
for address, pid in ((sys.argv[1], 1), (sys.argv[2], 0)):
    try:
        initialize(address, 2, pid, timeout=1.0)
    except ValueError as e:
        print(e)
    else:
        sys.exit(f"initialize({address!r}, 2, {pid}) did not raise")
"""


def test_unreachable_coordinator_and_a_port_in_use_are_named():
    """Process 1 names a coordinator that does not answer; process 0 names a port it cannot serve on."""
    with socket.socket() as busy:
        busy.bind(("", 0))
        busy.listen()
        port = busy.getsockname()[1]
        unreachable = f"127.0.0.1:{_launch.free_port()}"
        args = [sys.executable, "-c", _TWO_COORDINATORS, unreachable, f"127.0.0.1:{port}"]
        proc = subprocess.run(args, env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-4000:]
    first, second = proc.stdout.splitlines()[-2:]
    assert first.startswith(f"coordinator_address {unreachable} is unreachable from process 1 after 1.0 s")
    assert f"coordinator_address 127.0.0.1:{port}: process 0 cannot serve on port {port}" in second


def test_processes_with_different_counts_are_refused_by_all():
    address = f"127.0.0.1:{_launch.free_port()}"
    procs = [_initialize(address, 2, 0, 20.0), _initialize(address, 3, 1, 20.0)]
    errs = [p.communicate(timeout=120)[1] for p in procs]
    assert all(p.returncode != 0 for p in procs)
    assert "num_processes = 3 on process 1, but the coordinator's run has 2 processes" in errs[1]
    assert "the processes disagree on num_processes (by process id: {0: 2, 1: 3}" in errs[0]
