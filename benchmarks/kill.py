"""SIGKILL a running `peridax run` 50 times at random moments, resume it each time, compare with an uninterrupted run.

Commits are in place (rows and a checkpoint slot, then an fsync'd counter; see peridax.io._store), so
most kills land between or inside in-place commits; the copy-and-swap ones are the first chunk and
the end of a run. Every kill: the results file must open, hold exactly the completed chunks (bit-identical to the
uninterrupted run's first saves) and a checkpoint equal to its last save; the final resumed run
must equal the uninterrupted one bit for bit. Also measures the wall time of the default scene
through the real entry point (`python -m peridax run`, compile included).

    python benchmarks/kill.py [--kills 50] [--skip-default]

Writes benchmarks/results/kill.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import peridax as pdx  # noqa: E402
from peridax import io as io  # noqa: E402

# the default scene on a 32 x 32 grid (m = 3), 240 saves of 1 step: many chunks to land kills in
SCENE = [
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
    p = peridax(["run", "--out", str(ref_dir), *SCENE], env)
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
    proc, done = peridax(["run", "--out", str(out), *SCENE], env), 0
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
            proc = peridax(["run", "--out", str(out), *SCENE], env)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kills", type=int, default=50)
    parser.add_argument("--skip-default", action="store_true", help="do not time the default scene")
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env["JAX_COMPILATION_CACHE_DIR"], env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(work / "cache"), "0"
        result = {"kill": kill_experiment(args.kills, env, work, random.Random(2026))}
        if not args.skip_default:
            env.pop("JAX_COMPILATION_CACHE_DIR")  # the default scene as a user runs it: compile included
            result["default_scene"] = default_scene(env, work)
    result["machine"] = {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average_1min_at_end": os.getloadavg()[0],
        "note": "2 CPU cores shared with other jobs: wall times are indicative only",
    }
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
    path = ROOT / "benchmarks" / "results" / "kill.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
