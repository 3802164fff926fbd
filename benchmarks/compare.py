"""Throughput of two versions of peridax in one run: ``Model.force`` and a whole ``simulate`` step, after over before.

Each version runs in its own child process (its folder first on ``sys.path``), which
compiles :mod:`throughput`'s force and step for the scene (periodic ``n x n`` grid, ``m``,
exponential potential, constant J) and then runs one call at each request of this
process. The calls of both versions take turns (:func:`harness.interleaved`; each turn
repeats its call for ``BURST_S`` inside its child and reports the best time there), so
that load on a shared machine falls on both alike. Rates
are bond-updates per second of wall time and per CPU-second; the step rate is the
marginal cost of a step (:func:`throughput.prepare_step`).

    python -m benchmarks compare --before /work/main                 # a folder holding peridax/
    python -m benchmarks compare --before main --grids 512 2048 --ratios 3 12   # a git revision
    python -m benchmarks compare --before main --grids 128 --ratios 3 --dtypes float32 --steps 20

``--before``/``--after``: a folder with a ``peridax/`` package, or a git revision of this
repository (exported with ``git archive`` into a temporary folder). ``--after`` defaults
to this checkout. Writes ``benchmarks/results/compare.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

from benchmarks import harness

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent
PREFIX = "@@compare "  # marks the protocol's lines among whatever else a child prints
BURST_S = 0.05  # each turn of a version repeats its call for this long (s) and reports the best time


def source(spec: str, scratch: pathlib.Path) -> tuple[pathlib.Path, str]:
    """The folder holding ``peridax/`` for ``spec`` (a folder or a git revision of this repository) and its description."""
    folder = pathlib.Path(spec)
    if (folder / "peridax" / "__init__.py").is_file():
        return folder.resolve(), f"{folder.resolve()} at {_describe(folder)}"
    commit = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", f"{spec}^{{commit}}"], capture_output=True, text=True, check=False
    )
    if commit.returncode:
        raise ValueError(
            f"--before/--after must be a folder holding peridax/ or a git revision of {REPO}, got {spec!r}: {commit.stderr.strip()}"
        )
    sha = commit.stdout.strip()
    target = scratch / sha[:12]
    target.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", sha, "peridax"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target, f"git revision {spec} = {sha}"


def _describe(folder: pathlib.Path) -> str:
    run = subprocess.run(
        ["git", "-C", str(folder), "describe", "--always", "--dirty"], capture_output=True, text=True, check=False
    )
    return run.stdout.strip() or "(not a git checkout)"


class Version:
    """A child process running one version of peridax, answering one request per line."""

    def __init__(self, label: str, root: pathlib.Path):
        # the version's peridax first; this checkout after it for the benchmarks package (its peridax is shadowed)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), str(REPO)])}
        self.label = label
        self.child = subprocess.Popen(
            [sys.executable, str(HERE / "compare.py"), "--worker", str(root)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.peridax = self.ask(op="hello")["peridax"]

    def ask(self, **request):
        """Send ``request``; the child's answer (it raises here if the child failed)."""
        self.child.stdin.write(json.dumps(request) + "\n")
        self.child.stdin.flush()
        for line in self.child.stdout:
            if line.startswith(PREFIX):
                answer = json.loads(line[len(PREFIX) :])
                if "error" in answer:
                    raise RuntimeError(f"{self.label} version: {answer['error']}")
                return answer
        raise RuntimeError(f"{self.label} version: the child process exited ({self.child.wait()}) without answering {request}")

    def close(self) -> None:
        self.child.stdin.close()
        self.child.wait()


def worker(root: str) -> None:
    """The child's loop: ``hello``, ``prepare`` (a scene's calls), ``call`` (one, timed here), ``result`` (rates from best times)."""
    import time

    import jax

    import peridax
    from benchmarks import throughput

    jax.config.update("jax_enable_x64", True)  # this child's own process: the float64 rows are float64

    if not pathlib.Path(peridax.__file__).resolve().is_relative_to(pathlib.Path(root).resolve()):
        raise RuntimeError(f"imported peridax from {peridax.__file__}, not from {root}")
    calls, prepared = {}, {}

    def answer(**out) -> None:
        print(PREFIX + json.dumps(out), flush=True)

    for line in sys.stdin:
        request = json.loads(line)
        try:
            if request["op"] == "hello":
                answer(peridax=str(pathlib.Path(peridax.__file__).parent))
            elif request["op"] == "prepare":
                model = throughput.periodic_model(request["n"], request["m"])
                u = throughput.field(request["n"], request["dtype"])
                prepared = {
                    "force": throughput.prepare_force(model, u),
                    "step": throughput.prepare_step(model, u, request["steps"]),
                }
                calls = {name: call for group, _ in prepared.values() for name, call in group.items()}
                answer(calls=list(calls), K=len(model.offsets))
            elif request["op"] == "call":  # repeated for BURST_S: idle threads wake up once per turn, not once per call
                best, start = [float("inf")] * 2, time.perf_counter()
                while time.perf_counter() - start < BURST_S or best[0] == float("inf"):
                    t0, c0 = time.perf_counter(), time.process_time()
                    calls[request["name"]]()
                    best = [min(best[0], time.perf_counter() - t0), min(best[1], time.process_time() - c0)]
                answer(wall_s=best[0], cpu_s=best[1])
            else:
                answer(**{key: result(request["times"]) for key, (_, result) in prepared.items()})
        except Exception as err:  # reported to the parent, which raises it with the version's name  # noqa: BLE001
            answer(error=f"{type(err).__name__}: {err}")


def compare_row(versions: dict, n: int, m: int, dtype: str, steps: int | None, seconds: float) -> dict:
    """One scene timed in both versions, in turns: each version's rates and after / before."""
    names = {label: v.ask(op="prepare", n=n, m=m, dtype=dtype, steps=steps) for label, v in versions.items()}
    calls = {
        f"{label}:{name}": (lambda v=v, name=name: tuple(v.ask(op="call", name=name).values()))
        for label, v in versions.items()
        for name in names[label]["calls"]
    }
    times = harness.interleaved(calls, seconds, self_timed=True)
    row = {"n": n, "m": m, "dtype": dtype, "K": names["after"]["K"]}
    for label, v in versions.items():
        row[label] = v.ask(op="result", times={name: times[f"{label}:{name}"] for name in names[label]["calls"]})
    row["after_over_before"] = {
        f"{kind} ({clock})": row["after"][kind][rate] / row["before"][kind][rate]
        for kind in ("force", "step")
        for clock, rate in (("wall", "bond_updates_per_s"), ("cpu", "cpu_bond_updates_per_core_s"))
    }
    row["same_program"] = {
        kind: row["after"][kind]["program"]["hlo_digest"] == row["before"][kind]["program"]["hlo_digest"]
        for kind in ("force", "step")
        if "program" in row["before"][kind]
    }
    return row


def print_row(row: dict) -> None:
    g = {
        label: {kind: row[label][kind]["bond_updates_per_s"] / 1e9 for kind in ("force", "step")} for label in ("before", "after")
    }
    r = row["after_over_before"]
    print(
        f"{row['n']:5d} {row['m']:3d} {row['K']:4d} {row['dtype']:>8} | {g['before']['force']:7.3f} {g['after']['force']:7.3f} {r['force (wall)']:6.3f}"
        f" {r['force (cpu)']:6.3f} | {g['before']['step']:7.3f} {g['after']['step']:7.3f} {r['step (wall)']:6.3f} {r['step (cpu)']:6.3f}"
        f" | same program: {row['same_program']}",
        flush=True,
    )


def main(argv=None) -> dict:
    parser = harness.parser(__doc__, "compare.json", quick="this checkout against itself at 16^2, m = 3, float32, 2 steps")
    parser.add_argument("--before", default="main", help="folder holding peridax/, or a git revision (default: main)")
    parser.add_argument("--after", default=str(REPO), help="folder holding peridax/, or a git revision (default: this checkout)")
    parser.add_argument("--grids", type=int, nargs="+", default=[512, 2048])
    parser.add_argument("--ratios", type=int, nargs="+", default=[3, 12])
    parser.add_argument("--dtypes", nargs="+", choices=("float32", "float64"), default=["float32", "float64"])
    parser.add_argument(
        "--steps", type=int, default=None, help="steps S of the step timing (S and 2S per call; default: automatic)"
    )
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time of the interleaved rounds per scene")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args.worker)
    if args.quick:
        args.before, args.after, args.grids, args.ratios = str(REPO), str(REPO), [16], [3]
        args.dtypes, args.steps, args.seconds = ["float32"], 2, 0.1
    for name, values in (("--grids", args.grids), ("--ratios", args.ratios)):
        if min(values) < 2:
            raise ValueError(f"{name} must be >= 2, got {values}")
    if args.steps is not None and args.steps < 2:
        raise ValueError(f"--steps must be >= 2 (a one-step scan compiles differently), got {args.steps}")
    with tempfile.TemporaryDirectory(prefix="peridax-compare-") as scratch:
        roots = {label: source(spec, pathlib.Path(scratch)) for label, spec in (("before", args.before), ("after", args.after))}
        versions = {label: Version(label, root) for label, (root, _) in roots.items()}
        try:
            return _run(
                args,
                versions,
                {label: {"source": text, "peridax": versions[label].peridax} for label, (_, text) in roots.items()},
            )
        finally:
            for v in versions.values():
                v.close()


def _run(args, versions: dict, described: dict) -> dict:
    print(f"before: {described['before']['source']}\nafter:  {described['after']['source']}")
    print(
        f"{'n':>5} {'m':>3} {'K':>4} {'dtype':>8} | force G/s: before   after  ×wall   ×cpu | step G/s: before   after  ×wall   ×cpu"
    )
    rows, out = [], {}
    for n in args.grids:
        for m in args.ratios:
            for dtype in args.dtypes:
                rows.append(compare_row(versions, n, m, dtype, args.steps, args.seconds))
                print_row(rows[-1])
                out = harness.write_json(
                    args.out, {"versions": described, "steps": args.steps, "seconds": args.seconds, "rows": rows}
                )
    return out


if __name__ == "__main__":
    main()
