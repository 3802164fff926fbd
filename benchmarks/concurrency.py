"""Two peridax processes on one run folder, started together: one proceeds, the other is refused at once.

Trials of two `peridax resume DIR`, and of `peridax run --overwrite --out DIR` plus `peridax resume DIR`,
on a copy of an interrupted run (a 24 x 24 standing wave, 1 of 2000 saves done). A trial passes when
exactly one process is refused with the message naming the other's pid and host, while the other
still runs (it is then stopped: the remaining run is not the point). Records the refused process's
wall time (Python start-up and imports included) and the counts.

    python benchmarks/concurrency.py [--trials 20]

Writes benchmarks/results/concurrency.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import peridax as pdx  # noqa: E402
from peridax import scene as _scene  # noqa: E402
from peridax.cli import _execute  # noqa: E402

SCENE = ("grid.shape=[24,24]", "material.horizon=0.125", "time.duration=2.0", "outputs.saves=2000", "outputs.figures=false")


def interrupted_run(directory: Path) -> None:
    """A run folder holding the first chunk of a long run, as a kill would leave it."""
    setup = _scene.build(_scene.load("standing_wave", SCENE))
    w = _execute.create_writer(setup, directory)
    part = next(
        iter(
            pdx.integrate.simulate_chunks(
                setup.model, setup.u0, setup.v0, dt=setup.dt, chunks=setup.saves, steps_per_chunk=setup.steps_per_save
            )
        )
    )
    fields, diagnostics = _execute._diagnose(setup, part)
    w.append(part, fields=fields, diagnostics=diagnostics, checkpoint=_execute._checkpoint(setup, part, 1))
    w.close()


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=20)
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env["JAX_COMPILATION_CACHE_DIR"], env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(work / "cache"), "0"
        interrupted_run(work / "base")
        scene_args = [a for s in SCENE for a in ("--set", s)]
        pairs = {
            "two resumes": lambda d: [["resume", str(d)], ["resume", str(d)]],
            "run --overwrite and resume": lambda d: [
                ["run", "standing_wave", "--out", str(d), "--overwrite", *scene_args],
                ["resume", str(d)],
            ],
        }
        for label, commands in pairs.items():
            rows = []
            for i in range(args.trials):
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
                write(result)  # after every trial: a cut-short benchmark keeps what it measured


def write(result: dict) -> None:
    result["command"] = "python benchmarks/concurrency.py"
    result["machine"] = {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "note": "2 CPU cores shared with other jobs: the refused wall time is mostly Python and JAX start-up",
    }
    path = ROOT / "benchmarks" / "results" / "concurrency.json"
    path.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
