"""Saves per second over a long run: the commit cost must not grow with the file (in-place commits).

A 32 x 32 standing wave with 10^4 saves of one step each, written by peridax's own run loop
(simulate_chunks -> diagnostics -> ResultsWriter.append, as `peridax run` does). Reports, for each
block of 1000 saves, the saves/s of the whole loop and of the commits alone, and the file size.
``--commits-only`` commits one computed chunk over and over (no simulation: the writer's own cost,
free of JAX's asynchronous dispatch, which the loop's commit time partly absorbs).

    python benchmarks/commit_rate.py [--saves 10000] [--block 1000] [--commits-only | --interleaved N]

``--interleaved N``: the writer's commits alone (one computed chunk; wall and CPU time per commit,
``time.process_time``), and after each block N commits of the same chunk on a fresh file: the ratio
long/fresh per block cancels the machine's load (both see the same load within seconds), so it
measures what the commit scheme costs as the file grows.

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
    writer = _execute.create_writer(setup, directory)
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


def _writer(directory: Path, saves: int):
    """A results writer for the 32^2 standing wave with ``saves`` saves of one step, and its setup."""
    overrides = (
        "grid.shape=[32,32]",
        "material.horizon=0.09375",
        "time.duration=1.0",
        f"outputs.saves={saves}",
        "outputs.figures=false",
    )
    scene = _scene.load("standing_wave", overrides)
    setup = _scene.build(scene)
    info, grid = cli.describe(setup), _execute.grid_record(setup)
    writer = io.ResultsWriter.create(directory, scene_text=scene.text, name=scene.name, info=info, grid=grid, saves=setup.saves)
    return setup, writer


def _commits(setup, writer, parts, first: int, count: int) -> tuple[float, float]:
    """Wall and CPU (``time.process_time``) seconds per commit of ``count`` commits, from chunk ``first``."""
    wall, cpu = 0.0, 0.0
    for c in range(first, first + count):
        part, fields, diagnostics = parts[min(c, 1)]
        checkpoint = _execute._checkpoint(setup, part, c + 1)
        w0, c0 = time.perf_counter(), time.process_time()
        writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=checkpoint)
        wall, cpu = wall + time.perf_counter() - w0, cpu + time.process_time() - c0
    return wall / count, cpu / count


WARM_UP = 5  # untimed first commits of each fresh file


def interleaved(saves: int, block: int, reference: int, directory: Path) -> list[dict]:
    """Per block of the long file's commits, the same commit on a fresh file (``reference`` commits) right after:
    the ratio of the two per-commit times cancels the machine's load, which both see alike."""
    setup, writer = _writer(directory / "long", saves)
    chunks = pdx.integrate.simulate_chunks(setup.model, setup.u0, setup.v0, dt=setup.dt, chunks=setup.saves, steps_per_chunk=1)
    parts = [(p, *_execute._diagnose(setup, p)) for p in (next(chunks), next(chunks))]
    rows = []
    for b in range(saves // block):
        wall, cpu = _commits(setup, writer, parts, b * block, block)
        fresh_setup, fresh = _writer(directory / f"fresh{b}", reference + WARM_UP + 1)
        _commits(fresh_setup, fresh, parts, 0, WARM_UP)  # the first commits create the datasets: not timed
        ref_wall, ref_cpu = _commits(fresh_setup, fresh, parts, WARM_UP, reference)
        fresh.close(xdmf=False)
        row = {"saves": (b + 1) * block, "file_MB": round(os.path.getsize(writer.path) / 1e6, 1)}
        row |= {"commit_ms": round(1e3 * wall, 2), "commit_cpu_ms": round(1e3 * cpu, 2)}
        row |= {"fresh_ms": round(1e3 * ref_wall, 2), "fresh_cpu_ms": round(1e3 * ref_cpu, 2)}
        row |= {"wall_ratio": round(wall / ref_wall, 3), "cpu_ratio": round(cpu / ref_cpu, 3)}
        print(row, flush=True)
        rows.append(row)
    writer.close(xdmf=False)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--saves", type=int, default=10000)
    parser.add_argument("--block", type=int, default=1000)
    parser.add_argument("--commits-only", action="store_true", help="commit one computed chunk repeatedly")
    parser.add_argument("--interleaved", type=int, default=0, metavar="N", help="after each block, N commits on a fresh file")
    args = parser.parse_args()
    if args.interleaved:
        with tempfile.TemporaryDirectory() as tmp:
            rows = interleaved(args.saves, args.block, args.interleaved, Path(tmp))
        _record("interleaved", rows, args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        rows = measure(args.saves, args.block, Path(tmp), args.commits_only)
    rates = [r["saves_per_s"] for r in rows[1:]]  # the first block includes compilation
    commits = [r["commits_per_s"] for r in rows]
    _record(
        "commits_only" if args.commits_only else "run_loop",
        {
            "blocks": rows,
            "saves_per_s_min_over_max_after_first_block": round(min(rates) / max(rates), 3),
            "commits_per_s_min_over_max": round(min(commits) / max(commits), 3),
        },
        args,
    )


def _record(key: str, value, args) -> None:
    """Merge ``value`` under ``key`` into benchmarks/results/commit_rate.json, with the machine."""
    path = ROOT / "benchmarks" / "results" / "commit_rate.json"
    result = json.loads(path.read_text()) if path.exists() else {}
    if key == "interleaved":
        ratios = [r["wall_ratio"] for r in value]
        cpu = [r["cpu_ratio"] for r in value]
        value = {
            "saves": args.saves,
            "block": args.block,
            "fresh_commits_per_block": args.interleaved,
            "blocks": value,
            "wall_ratio_max_over_min": round(max(ratios) / min(ratios), 3),
            "cpu_ratio_max_over_min": round(max(cpu) / min(cpu), 3),
        }
    result[key] = value | {"load_average_1min_at_end": os.getloadavg()[0]}
    result |= {
        "command": "python benchmarks/commit_rate.py [--commits-only | --interleaved N]",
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
