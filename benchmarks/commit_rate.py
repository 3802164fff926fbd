"""Saves per second over a long run: the commit cost must not grow with the file (in-place commits).

A 32 x 32 standing wave with 10^4 saves of one step each, written by the run loop of `peridax run`
rebuilt on the public API (``pdx.integrate.simulate_chunks`` -> the scene's diagnostics,
``pdx.fracture.SAVED`` -> ``pdx.io.ResultsWriter.append`` with a ``pdx.io.Checkpoint``). Reports, for each
block of 1000 saves, the saves/s of the whole loop and of the commits alone, and the file size.
``--commits-only`` commits one computed chunk over and over (no simulation: the writer's own cost,
free of JAX's asynchronous dispatch, which the loop's commit time partly absorbs).

    python -m benchmarks commit_rate [--saves 10000] [--block 1000] [--commits-only | --turns | --profile N]

``--turns``: the writer's commits alone (one computed chunk), each commit of the long file taken in
turn with one commit of a fresh file (a new one per window of ``--block`` saves, of ``--fresh-saves``
planned saves, by default as many as the long file), so that both see
the same load of the shared disk and CPU. Per window: saves/s = 1 / the median commit time, its
ratio to the first window and to the fresh file's, the quartiles of the commit times, and the median
CPU time (``time.process_time``) per commit. ``--profile N``: cProfile of N commits, the functions
with the most own time per commit.

Merges each mode's entry into ``results/commit_rate.json`` (``--out``). ``--quick``: 20 saves in
blocks of 10.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

import peridax as pdx
from benchmarks import harness


def _setup(saves: int):
    """The 32^2 standing wave with ``saves`` saves of one step each (10^-4 s of the wave per save: 1 s for 10^4)."""
    overrides = (
        "grid.shape=[32,32]",
        "material.horizon=0.09375",
        f"time.duration={saves * 1e-4:g}",
        f"outputs.saves={saves}",
        "outputs.figures=false",
    )
    setup = pdx.scene.load("standing_wave", overrides).build()
    assert setup.steps_per_save == 1, setup.steps_per_save
    return setup


def create_writer(setup, directory: Path) -> pdx.io.ResultsWriter:
    """A results file for the run of ``setup`` in ``directory``: its scene, a few constants, its grid and planned saves."""
    grid = setup.model.grid
    x = np.asarray(grid.coordinates(), np.float64)
    record = {"shape": grid.shape, "spacing": grid.spacing, "boundary": grid.boundary, "x": x[:, 0, 0], "y": x[0, :, 1]}
    record |= {"xy": x.reshape(-1, 2), "mask": grid.mask.astype(np.uint8)}
    info = {"horizon": float(setup.model.material.horizon), "dt": float(setup.dt), "steps": setup.saves * setup.steps_per_save}
    return pdx.io.ResultsWriter.create(
        directory, scene_text=setup.scene.text, name=setup.scene.name, info=info, grid=record, saves=setup.saves
    )


def diagnose(setup, part) -> tuple[dict, dict]:
    """The scene's derived fields and diagnostics at each save of a chunk (``pdx.fracture.SAVED``), as a run stores them."""
    names = setup.fields + setup.diagnostics
    values: dict[str, list] = {n: [] for n in names}
    for t, u in zip(np.asarray(part.t), part.u):
        collar = setup.collar_at(float(t))
        for n in names:
            values[n].append(np.asarray(pdx.fracture.SAVED[n](setup.model, u, collar)))
    stacked = {n: np.stack(v) for n, v in values.items()}
    return {n: stacked[n] for n in setup.fields}, {n: stacked[n] for n in setup.diagnostics}


def _chunks(setup):
    return pdx.integrate.simulate_chunks(setup.model, setup.u0, setup.v0, dt=setup.dt, chunks=setup.saves, steps_per_chunk=1)


def measure(saves: int, block: int, directory: Path, commits_only: bool) -> list[dict]:
    setup = _setup(saves)
    writer = create_writer(setup, directory)
    chunks = _chunks(setup)
    if commits_only:
        first, second = next(chunks), next(chunks)
        chunks = (first if c == 0 else second for c in range(setup.saves))
    rows, commit, start = [], 0.0, time.perf_counter()
    for c, part in enumerate(chunks):
        fields, diagnostics = diagnose(setup, part)
        t0 = time.perf_counter()
        writer.append(
            part,
            fields=fields,
            diagnostics=diagnostics,
            checkpoint=pdx.io.Checkpoint.after_chunk(part, c + 1, setup.steps_per_save, setup.key),
        )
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


class _Committer:
    """A results file of the benchmark's run, committed to chunk by chunk with one computed chunk (no simulation)."""

    def __init__(self, directory: Path, saves: int, parts):
        self.setup, self.parts, self.count = _setup(saves), parts, 0
        self.writer = create_writer(self.setup, directory)

    def commit(self) -> tuple[float, float]:
        """Commit the next chunk; its wall and CPU (``time.process_time``) seconds."""
        part, fields, diagnostics = self.parts[min(self.count, 1)]
        state = pdx.io.Checkpoint.after_chunk(part, self.count + 1, self.setup.steps_per_save, self.setup.key)
        w0, c0 = time.perf_counter(), time.process_time()
        self.writer.append(part, fields=fields, diagnostics=diagnostics, checkpoint=state)
        self.count += 1
        return time.perf_counter() - w0, time.process_time() - c0


WARM_UP = 5  # untimed first commits of each fresh file (the first one builds the datasets)


def _parts(saves: int):
    """The first two chunks of the run, with their derived fields and diagnostics."""
    setup = _setup(saves)
    chunks = _chunks(setup)
    return [(p, *diagnose(setup, p)) for p in (next(chunks), next(chunks))]


def turns(saves: int, block: int, fresh_saves: int, directory: Path) -> list[dict]:
    """Per window of ``block`` saves of the long file, each commit taken in turn with one on a fresh file.

    The two see the same disk and CPU load within milliseconds (which goes first alternates), so the
    ratio of their window medians is about the file, not the machine. A new fresh file per window,
    of ``fresh_saves`` planned saves (the long file's size: the two differ only in the saves already
    committed), deleted after its window.
    """
    parts = _parts(saves)
    long = _Committer(directory / "long", saves, parts)
    rows = []
    for b in range(saves // block):
        fresh = _Committer(directory / f"fresh{b}", fresh_saves, parts)
        for _ in range(WARM_UP):
            fresh.commit()
        times: dict[str, list] = {"long": [], "fresh": []}
        for c in range(block):
            for name in ("long", "fresh") if c % 2 == 0 else ("fresh", "long"):
                times[name].append((long if name == "long" else fresh).commit())
        fresh.writer.close(xdmf=False)
        shutil.rmtree(directory / f"fresh{b}")
        rows.append(_window(b, block, times, os.path.getsize(long.writer.path)))
        print(rows[-1], flush=True)
    long.writer.close(xdmf=False)
    first = rows[0]["saves_per_s"]
    for row in rows:
        row["vs_first_window"] = round(row["saves_per_s"] / first, 3)
    return rows


def _window(b: int, block: int, times: dict, size: int) -> dict:
    """One window's medians: saves/s of the long and fresh file, CPU ms, spread (quartiles) of the long file's commits."""
    wall = {k: np.array([t[0] for t in v]) for k, v in times.items()}
    cpu = {k: float(np.median([t[1] for t in v])) for k, v in times.items()}
    long, fresh = float(np.median(wall["long"])), float(np.median(wall["fresh"]))
    quartiles = {k: [round(1e3 * float(q), 2) for q in np.percentile(v, [25, 75])] for k, v in wall.items()}
    return {
        "saves": f"{b * block + 1}-{(b + 1) * block}",
        "file_MB": round(size / 1e6, 1),
        "saves_per_s": round(1 / long, 1),
        "fresh_saves_per_s": round(1 / fresh, 1),
        "vs_fresh": round(fresh / long, 3),
        "commit_ms_quartiles": quartiles["long"],
        "fresh_commit_ms_quartiles": quartiles["fresh"],
        "cpu_ms": round(1e3 * cpu["long"], 3),
        "fresh_cpu_ms": round(1e3 * cpu["fresh"], 3),
        "cpu_vs_fresh": round(cpu["fresh"] / cpu["long"], 3),
    }


def profile(commits: int, directory: Path) -> dict:
    """cProfile of ``commits`` commits of one file after its first: ``ResultsWriter.append``'s time per commit,
    and the functions that take the most own time (the benchmark's building of the checkpoint included)."""
    parts = _parts(commits + 2)
    target = _Committer(directory / "profiled", commits + 2, parts)
    target.commit()
    profiler = cProfile.Profile()
    profiler.runcall(lambda: [target.commit() for _ in range(commits)])
    target.writer.close(xdmf=False)
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    rows = [
        {"function": f"{Path(f).name}:{line}({name})", "calls": nc, "ms_per_commit": round(1e3 * tt / commits, 3)}
        for (f, line, name), (_, nc, tt, _, _) in stats.items()
    ]
    append = next(ct for (f, _, name), (*_, ct, _) in stats.items() if f.endswith("_store.py") and name == "append")
    return {
        "commits": commits,
        "append_ms_per_commit": round(1e3 * append / commits, 3),
        "top_by_own_time": sorted(rows, key=lambda r: -r["ms_per_commit"])[:12],
    }


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "commit_rate.json", quick="20 saves in blocks of 10")
    parser.add_argument("--saves", type=int, default=10000)
    parser.add_argument("--block", type=int, default=1000)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--commits-only", action="store_true", help="commit one computed chunk repeatedly")
    mode.add_argument("--turns", action="store_true", help="long-file and fresh-file commits in turns, window medians")
    parser.add_argument("--fresh-saves", type=int, default=0, help="planned saves of the fresh files (default: --saves)")
    mode.add_argument("--profile", type=int, default=0, metavar="N", help="cProfile of N commits")
    args = parser.parse_args(argv)
    if args.quick:
        args.saves, args.block = 20, 10
    with tempfile.TemporaryDirectory() as tmp:
        if args.profile:
            return _record(args.out, "profile", profile(args.profile, Path(tmp)))
        if args.turns:
            fresh = args.fresh_saves or args.saves
            key = "turns" if fresh == args.saves else f"turns_fresh_{fresh}"
            summary = _turns_summary(turns(args.saves, args.block, fresh, Path(tmp)), args) | {"fresh_file_saves": fresh}
            return _record(args.out, key, summary)
        rows = measure(args.saves, args.block, Path(tmp), args.commits_only)
    rates = [r["saves_per_s"] for r in rows[1:]] or [r["saves_per_s"] for r in rows]  # the first block includes compilation
    commits = [r["commits_per_s"] for r in rows]
    return _record(
        args.out,
        "commits_only" if args.commits_only else "run_loop",
        {
            "blocks": rows,
            "saves_per_s_min_over_max_after_first_block": round(min(rates) / max(rates), 3),
            "commits_per_s_min_over_max": round(min(commits) / max(commits), 3),
        },
    )


def _turns_summary(rows: list[dict], args) -> dict:
    """The windows and their largest departures from 1: against the first window, and against the fresh file."""
    return {
        "saves": args.saves,
        "window": args.block,
        "windows": rows,
        "max_abs_departure_vs_first_window": round(max(abs(r["vs_first_window"] - 1) for r in rows), 3),
        "max_abs_departure_vs_fresh": round(max(abs(r["vs_fresh"] - 1) for r in rows), 3),
        "max_abs_departure_cpu_vs_fresh": round(max(abs(r["cpu_vs_fresh"] - 1) for r in rows), 3),
    }


def _record(path, key: str, value: dict) -> dict:
    """Merge ``value`` under ``key`` into the results file ``path`` (the other modes' entries kept), with the machine."""
    path = Path(path)
    result = harness.read_json(path) if path.exists() else {}
    result.pop("machine", None), result.pop("command", None)
    result[key] = value | {"load_average_1min_at_end": os.getloadavg()[0], "command": harness.command()}
    out = harness.write_json(path, result, indent=2)
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
