"""The command line under faults: SIGKILLs and resumes, a full disk, two processes on one run folder.

Each check starts real ``python -m peridax`` processes (the results written through the command
line, read back through ``peridax.io``); ``CHECK`` picks one, each with its own results file
(``results/CHECK.json``, or ``--out``):

``kill``: SIGKILL a running ``peridax run`` 50 times (``--kills``) at random moments, resume it
each time, compare with an uninterrupted run. Commits are in place (rows and a checkpoint slot,
then an fsync'd counter), so most kills land between or inside in-place commits; the
copy-and-swap ones are the first chunk and the end of a run. Every kill: the results file must
open, hold exactly the completed chunks (bit-identical to the uninterrupted run's first saves) and
a checkpoint equal to its last save; the final resumed run must equal the uninterrupted one bit
for bit. Also measures the wall time of the default scene through the real entry point
(``python -m peridax run``, compile included; ``--skip-default`` not).

``disk_full``: a full disk at 10 sizes from 100 KB to 2 MB: every run must end cleanly. Each size
is a fresh tmpfs of that size (``mount -t tmpfs``, needs root; ``--ulimit`` uses a file-size limit
instead) holding the run folder of ``peridax run standing_wave --set grid.shape=[24,24] --set
outputs.saves=60 --set outputs.figures=false`` (a results file of about 0.9 MB, so the small
sizes fail at the first commit and the large ones at the end-of-run copy or not at all). Checks:
exit status 0, or 1 with the documented message; never a signal (segfault); no temporary file
left; the results file opens and its committed saves load.

``concurrency``: two peridax processes on one run folder, started together: one proceeds, the
other is refused at once. Trials (``--trials``) of two ``peridax resume DIR``, and of ``peridax
run --overwrite --out DIR`` plus ``peridax resume DIR``, on a copy of an interrupted run (a 24 x 24
standing wave killed after its first of 2000 saves). A trial passes when exactly one process is
refused with the message naming the other's pid and host, while the other still runs (it is then
stopped). Records the refused process's wall time (Python start-up and imports included) and the
counts.

    python -m benchmarks robustness kill [--kills 50] [--skip-default]
    python -m benchmarks robustness disk_full [--ulimit]
    python -m benchmarks robustness concurrency [--trials 20]
    python -m benchmarks robustness --quick          # 2 kills, 2 sizes with --ulimit, 1 trial: the three in turn

(Formerly ``benchmarks/kill.py``, ``disk_full.py`` and ``concurrency.py``; the statistics of
``tests/test_cli.py``'s kill test are ``kill``'s.)
"""

from __future__ import annotations

import os
import random
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import peridax as pdx
from benchmarks import harness
from peridax import io

ROOT = harness.ROOT
CHECKS = ("kill", "disk_full", "concurrency")


# the default scene on a 32 x 32 grid (m = 3), 240 saves of 1 step: many chunks to land kills in
KILL_SCENE = [
    "--set",
    "grid.shape=[32,32]",
    "--set",
    "material.horizon=0.09375",
    "--set",
    "time.duration=3.0",
    "--set",
    "outputs.saves=240",
    "--set",
    "outputs.figures=false",
]
FIELDS = ("t", "u", "v", "kinetic", "potential", "work", "load_work", "collar_work")


def peridax(args, env):
    return subprocess.Popen(
        [sys.executable, "-m", "peridax", *args], env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def saves(path: Path) -> int:
    try:
        return io.completed_saves(path) if (path / io.RESULTS).exists() else 0
    except io.ResultsError:
        return 0


def kill_experiment(kills: int, env, work: Path, rng: random.Random) -> dict:
    ref_dir, out = work / "reference", work / "killed"
    p = peridax(["run", "--out", str(ref_dir), *KILL_SCENE], env)
    assert p.wait() == 0, p.stderr.read()
    ref = pdx.io.load(ref_dir)
    stats = {
        "kills": 0,
        "kills_before_file_existed": 0,
        "kills_before_new_chunk": 0,
        "kills_during_copy_and_swap": 0,
        "file_opened": 0,
        "only_completed_chunks": 0,
        "checkpoint_is_last_save": 0,
    }
    proc, done = peridax(["run", "--out", str(out), *KILL_SCENE], env), 0
    while stats["kills"] < kills:
        early = rng.random() < 0.2  # a fifth of the kills land at a random moment of start-up
        if early:
            time.sleep(rng.uniform(0.0, 3.0))
        else:
            while saves(out) <= done and proc.poll() is None:
                time.sleep(0.005)
            time.sleep(rng.uniform(0.0, 0.15))
        if proc.poll() is not None:
            raise RuntimeError("the run finished before the planned kills; use more saves")
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        stats["kills"] += 1
        stats["kills_during_copy_and_swap"] += (out / (io.RESULTS + ".tmp")).exists()  # first chunk or end of run
        if not (out / io.RESULTS).exists():  # killed before the file was created: nothing to check yet
            stats["kills_before_file_existed"] += 1
            proc = peridax(["run", "--out", str(out), *KILL_SCENE], env)
            continue
        stats["file_opened"] += 1  # completed_saves opens it
        if io.completed_saves(out) == 0:
            stats["kills_before_new_chunk"] += 1
            proc = peridax(["resume", str(out)], env)
            continue
        sol = pdx.io.load(out)
        n = sol.t.shape[0]
        stats["kills_before_new_chunk"] += n == done
        stats["only_completed_chunks"] += n == io.completed_saves(out) and all(
            np.array_equal(getattr(sol, f), getattr(ref, f)[:n]) for f in FIELDS
        )
        stats["checkpoint_is_last_save"] += np.array_equal(io.read_checkpoint(out).u, ref.u[n - 1])
        done = n
        proc = peridax(["resume", str(out)], env)
    assert proc.wait() == 0, proc.stderr.read()
    final = pdx.io.load(out)
    stats["resumed_identical"] = all(np.array_equal(getattr(final, f), getattr(ref, f)) for f in FIELDS)
    stats["saves"] = int(ref.t.shape[0])
    return stats


def default_scene(env, work: Path) -> dict:
    start = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "peridax", "run", "--out", str(work / "default")],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - start
    assert p.returncode == 0, p.stderr
    info = io.read_info(work / "default", with_fields=False)
    return {
        "wall_s": round(wall, 1),
        "command": "python -m peridax run",
        "grid": info.grid["shape"].tolist(),
        "steps": int(info.material["steps"]),
        "crack_length_m": round(float(info.attrs["summary_crack_length"]), 3),
        "energy_residual": float(info.attrs["summary_energy_residual"]),
    }


SIZES_KB = [100, 200, 300, 400, 600, 800, 1000, 1200, 1600, 2000]
RUN = ["run", "standing_wave", "--set", "grid.shape=[24,24]", "--set", "outputs.saves=60", "--set", "outputs.figures=false"]


def one(size_kb: int, work: Path, env: dict, ulimit: bool) -> dict:
    mount = work / f"disk{size_kb}"
    mount.mkdir()
    limit = size_kb * 1024
    if not ulimit:
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mount)], check=True)
    try:
        out = mount / "run"
        p = subprocess.run(
            [sys.executable, "-m", "peridax", *RUN, "--out", str(out)],
            env=env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
            preexec_fn=(lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))) if ulimit else None,
        )
        left = sorted(q.name for q in out.glob("*.tmp*")) if out.exists() else []
        try:
            saves, status = io.completed_saves(out), io.read_info(out, with_fields=False).status
            readable = saves == 0 or io.load(out).t.shape[0] == saves
        except io.ResultsError as e:
            saves, status, readable = None, None, f"unreadable: {e}"
        message = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
        return {
            "size_kB": size_kb,
            "exit_status": p.returncode,
            "documented_message": p.returncode == 0 or "could not write to" in message,
            "message": message[:300],
            "leftover_temporary_files": left,
            "saves_kept": saves,
            "status": status,
            "saves_readable": readable,
            "file_bytes": (out / io.RESULTS).stat().st_size if (out / io.RESULTS).exists() else 0,
        }
    finally:
        if not ulimit:
            subprocess.run(["umount", str(mount)], check=True)


LOCK_SCENE = ("grid.shape=[24,24]", "material.horizon=0.125", "time.duration=2.0", "outputs.saves=2000", "outputs.figures=false")


def interrupted_run(directory: Path, env: dict) -> None:
    """A run folder holding the first saves of a long run, as a kill leaves it: ``peridax run`` SIGKILLed after its first commit."""
    proc = peridax(["run", "standing_wave", "--out", str(directory), *[a for s in LOCK_SCENE for a in ("--set", s)]], env)
    while saves(directory) < 1 and proc.poll() is None:
        time.sleep(0.01)
    if proc.poll() is not None:
        raise RuntimeError(f"the run to interrupt ended first (rc {proc.returncode}): {proc.stderr.read()[-2000:]}")
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def trial(commands: list[list[str]], env: dict) -> dict:
    start = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "peridax", *c], env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for c in commands
    ]
    while all(p.poll() is None for p in procs):
        time.sleep(0.01)
    first = next(p for p in procs if p.poll() is not None)
    refused_s = time.perf_counter() - start
    other = procs[1 - procs.index(first)]
    still_running = other.poll() is None
    other.send_signal(signal.SIGKILL)
    other.wait()
    err = first.stderr.read()
    named = f"in use by another peridax process (pid {other.pid} on host {socket.gethostname()})" in err
    return {
        "refused_first": first.returncode == 1 and named,
        "other_was_running": still_running,
        "refused_wall_s": round(refused_s, 2),
        "refused_stderr": err.strip().splitlines()[-1] if err.strip() else "",
    }


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "kill.json", quick="2 kills, 2 disk sizes under --ulimit, 1 trial of each pair")
    parser.add_argument("check", nargs="?", choices=CHECKS, help="which check (required unless --quick: all three)")
    parser.add_argument("--kills", type=int, default=50, help="kill: SIGKILLs of the run")
    parser.add_argument("--skip-default", action="store_true", help="kill: do not time the default scene")
    parser.add_argument("--ulimit", action="store_true", help="disk_full: a file-size limit (ulimit -f) instead of a tmpfs")
    parser.add_argument("--trials", type=int, default=20, help="concurrency: trials of each pair of commands")
    args = parser.parse_args(argv)
    if args.check is None and not args.quick:
        parser.error(f"robustness needs CHECK, one of {', '.join(CHECKS)} (or --quick, which runs all three briefly)")
    if args.quick:
        args.kills, args.skip_default, args.ulimit, args.trials = 2, True, True, 1
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    sizes = SIZES_KB[::5] if args.quick else SIZES_KB
    run = {
        "kill": lambda out: kill_check(args.kills, args.skip_default, env, out),
        "disk_full": lambda out: disk_full_check(args.ulimit, env, out, sizes),
        "concurrency": lambda out: concurrency_check(args.trials, env, out),
    }
    results = {}
    for check in [args.check] if args.check else CHECKS:
        # each check's own file beside --out, unless --out names one file for the one check asked for
        out = Path(args.out) if args.check and Path(args.out).name != "kill.json" else harness.beside(args.out, f"{check}.json")
        results[check] = run[check](out)
    return results


def kill_check(kills: int, skip_default: bool, env: dict, path: Path) -> dict:
    """``kill``: the kill experiment and the default scene's wall time, printed and written to ``path``."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env = {**env, "JAX_COMPILATION_CACHE_DIR": str(work / "cache"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
        result = {"kill": kill_experiment(kills, env, work, random.Random(2026))}
        if not skip_default:
            env.pop("JAX_COMPILATION_CACHE_DIR")  # the default scene as a user runs it: compile included
            result["default_scene"] = default_scene(env, work)
    k = result["kill"]
    print(f"{'SIGKILLs':34s} {k['kills']}")
    for key in (
        "kills_before_file_existed",
        "file_opened",
        "only_completed_chunks",
        "checkpoint_is_last_save",
        "kills_during_copy_and_swap",
        "kills_before_new_chunk",
    ):
        print(f"{key.replace('_', ' '):34s} {k[key]}")
    print(f"{'final resumed run bit-identical':34s} {k['resumed_identical']}")
    if "default_scene" in result:
        d = result["default_scene"]
        print(
            f"{'default scene wall time (s)':34s} {d['wall_s']}  ({d['grid'][0]}x{d['grid'][1]}, {d['steps']} steps, compile included)"
        )
    print(f"wrote {path}")
    return harness.write_json(path, result, indent=2)


def disk_full_check(ulimit: bool, env: dict, path: Path, sizes=SIZES_KB) -> dict:
    """``disk_full``: one run per disk size; the mode's rows merged into ``path`` (the other mode's kept)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**env, "JAX_COMPILATION_CACHE_DIR": str(Path(tmp) / "cache"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
        rows = []
        for size in sizes:
            rows.append(one(size, Path(tmp), env, ulimit))
            print(rows[-1], flush=True)
    mode = "ulimit -f" if ulimit else "tmpfs"
    result = harness.read_json(path) if path.exists() else {}
    result.pop("machine", None), result.pop("command", None)
    result[mode] = {
        "rows": rows,
        "all_clean": all(
            r["exit_status"] in (0, 1)
            and r["documented_message"]
            and not r["leftover_temporary_files"]
            and r["saves_readable"] is True
            for r in rows
        ),
    }
    print(f"wrote {path}")
    return harness.write_json(path, result, indent=2)


def concurrency_check(trials: int, env: dict, path: Path) -> dict:
    """``concurrency``: ``trials`` of each pair of commands on copies of one interrupted run, written after every trial."""
    result: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env = {**env, "JAX_COMPILATION_CACHE_DIR": str(work / "cache"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
        interrupted_run(work / "base", env)
        scene_args = [a for s in LOCK_SCENE for a in ("--set", s)]
        pairs = {
            "two resumes": lambda d: [["resume", str(d)], ["resume", str(d)]],
            "run --overwrite and resume": lambda d: [
                ["run", "standing_wave", "--out", str(d), "--overwrite", *scene_args],
                ["resume", str(d)],
            ],
        }
        for label, commands in pairs.items():
            rows = []
            for i in range(trials):
                d = work / f"{label.replace(' ', '_')}_{i}"
                shutil.copytree(work / "base", d)
                rows.append(trial(commands(d), env))
                shutil.rmtree(d)
                print(label, i, rows[-1], flush=True)
                ok = sum(r["refused_first"] and r["other_was_running"] for r in rows)
                result[label] = {
                    "trials": len(rows),
                    "one_proceeds_other_refused_naming_it": ok,
                    "failures": len(rows) - ok,
                    "refused_wall_s_max": max(r["refused_wall_s"] for r in rows),
                    "example_message": rows[0]["refused_stderr"],
                    "rows": rows,
                }
                harness.write_json(path, result, indent=2)  # after every trial: a cut-short benchmark keeps what it measured
    return harness.write_json(path, result, indent=2)
