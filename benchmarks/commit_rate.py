"""Saves per second over a long run: the commit cost must not grow with the file (in-place commits).

A 32 x 32 standing wave with 10^4 saves of one step each, written by peridax's own run loop
(simulate_chunks -> diagnostics -> ResultsWriter.append, as `peridax run` does). Reports, for each
block of 1000 saves, the saves/s of the whole loop and of the commits alone, and the file size.
``--commits-only`` commits one computed chunk over and over (no simulation: the writer's own cost,
free of JAX's asynchronous dispatch, which the loop's commit time partly absorbs).

    python benchmarks/commit_rate.py [--saves 10000] [--block 1000] [--commits-only]

Writes benchmarks/results/commit_rate.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import peridax as pdx  # noqa: E402
from peridax import cli, io  # noqa: E402
from peridax import scene as _scene  # noqa: E402
from peridax.cli import _execute  # noqa: E402


def measure(saves: int, block: int, directory: Path, commits_only: bool) -> list[dict]:
    scene = _scene.load(
        "standing_wave",
        (
            "grid.shape=[32,32]",
            "material.horizon=0.09375",
            "time.duration=1.0",
            f"outputs.saves={saves}",
            "outputs.figures=false",
        ),
    )
    setup = _scene.build(scene)
    assert setup.steps_per_save == 1, setup.steps_per_save
    writer = io.ResultsWriter.create(
        directory,
        scene_text=scene.text,
        name=scene.name,
        info=cli.describe(setup),
        grid=_execute.grid_record(setup),
        saves=setup.saves,
    )
    chunks = pdx.integrate.simulate_chunks(setup.model, setup.u0, setup.v0, dt=setup.dt, chunks=setup.saves, steps_per_chunk=1)
    if commits_only:
        first, second = next(chunks), next(chunks)
        chunks = (first if c == 0 else second for c in range(setup.saves))
    rows, commit, start = [], 0.0, time.perf_counter()
    for c, part in enumerate(chunks):
        fields, diagnostics = _execute._diagnose(setup, part)
        t0 = time.perf_counter()
        writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=_execute._checkpoint(setup, part, c + 1))
        commit += time.perf_counter() - t0
        if (c + 1) % block == 0:
            wall = time.perf_counter() - start
            rows.append(
                {
                    "saves": c + 1,
                    "saves_per_s": round(block / wall, 1),
                    "commits_per_s": round(block / commit, 1),
                    "file_MB": round(os.path.getsize(writer.path) / 1e6, 1),
                }
            )
            print(rows[-1], flush=True)
            commit, start = 0.0, time.perf_counter()
    writer.close(xdmf=False)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--saves", type=int, default=10000)
    parser.add_argument("--block", type=int, default=1000)
    parser.add_argument("--commits-only", action="store_true", help="commit one computed chunk repeatedly")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rows = measure(args.saves, args.block, Path(tmp), args.commits_only)
    rates = [r["saves_per_s"] for r in rows[1:]]  # the first block includes compilation
    commits = [r["commits_per_s"] for r in rows]
    path = ROOT / "benchmarks" / "results" / "commit_rate.json"
    result = json.loads(path.read_text()) if path.exists() else {}
    result["commits_only" if args.commits_only else "run_loop"] = {
        "blocks": rows,
        "saves_per_s_min_over_max_after_first_block": round(min(rates) / max(rates), 3),
        "commits_per_s_min_over_max": round(min(commits) / max(commits), 3),
        "load_average_1min_at_end": os.getloadavg()[0],
    }
    result |= {
        "command": "python benchmarks/commit_rate.py [--commits-only]",
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "note": "2 CPU cores shared with other jobs (load average ~20): rates are indicative only",
        },
    }
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
