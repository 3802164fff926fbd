"""What every benchmark shares (timer, machine, JSON, figures, command line); run alone, an A/A timing check.

The interleaved timer, compilation with XLA's memory estimate, the machine description, the
JSON writer, figure saving, the markdown table printer and the command line (``--out``, ``--quick``).

Benchmarks are scripts, not tests: each prints a table and writes JSON under
``benchmarks/results/`` with :func:`write_json`, which records the machine
(:func:`machine`) and the command line beside the results. Each exposes ``main(argv=None)``
and does nothing at import; ``python -m benchmarks NAME [args]`` runs one. ``--quick`` runs
tiny sizes (seconds) and, unless ``--out`` is given, writes into a fresh temporary folder so
that the committed results are left as they are.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pathlib
import platform
import resource
import sys
import tempfile
import time
import warnings

import numpy as np

RESULTS = pathlib.Path(__file__).parent / "results"
ROOT = pathlib.Path(__file__).resolve().parents[1]  # the checkout: children run ``python -m benchmarks`` from here
_COMMAND = ["python", *sys.argv]  # the command line write_json records: the last one parsed by Parser


def interleaved(calls: dict, seconds: float = 1.5, min_rounds: int = 3, warm_up: bool = True, self_timed: bool = False) -> dict:
    """Best wall time and process CPU time (s) of each call, after one warm-up call each unless ``warm_up=False``.

    The calls take turns, round after round (in reverse order every other round, so that
    no call always follows the same one), for at least ``min_rounds`` rounds and
    ``seconds`` of wall time, so that a burst of load on a shared machine falls on all of
    them alike and the ratios of one run stay meaningful. ``self_timed``: each call
    returns its own ``(wall_s, cpu_s)`` (a call timed in another process).
    """
    for call in calls.values() if warm_up else ():
        call()
    best = {k: {"wall_s": np.inf, "cpu_s": np.inf, "calls": 0} for k in calls}
    rounds, start = 0, time.perf_counter()
    while rounds < min_rounds or time.perf_counter() - start < seconds:
        for k, call in list(calls.items())[:: 1 if rounds % 2 == 0 else -1]:
            t0, c0 = time.perf_counter(), time.process_time()
            measured = call()
            wall, cpu = measured if self_timed else (time.perf_counter() - t0, time.process_time() - c0)
            b = best[k]
            b["wall_s"], b["cpu_s"], b["calls"] = min(b["wall_s"], wall), min(b["cpu_s"], cpu), b["calls"] + 1
        rounds += 1
    return best


def rates(bonds: int, t: dict) -> dict:
    """Bond-updates per second of wall time and per CPU-second (``t``: ``wall_s``, ``cpu_s`` of one call)."""
    return {"bond_updates_per_s": bonds / t["wall_s"], "cpu_bond_updates_per_core_s": bonds / t["cpu_s"]}


def compiled(fn, *args, options: dict | None = None):
    """``fn`` compiled for ``args`` with XLA ``options`` (default ``peridax.compiler_options()``).

    Returns the executable, the compile time (s) and XLA's memory estimate (bytes:
    arguments + outputs + temporaries; ``None`` where the backend gives none).
    """
    import jax

    if options is None:
        import peridax

        options = peridax.compiler_options()
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # the options are chosen here: peridax's advice for nested entry points does not apply
        warnings.filterwarnings("ignore", message="peridax: a peridax entry point", category=RuntimeWarning)
        executable = jax.jit(fn, compiler_options=options).lower(*args).compile()
    seconds = time.perf_counter() - t0
    memory = None
    try:
        mem = executable.memory_analysis()
        memory = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    except Exception:  # memory analysis is backend-dependent
        pass
    return executable, seconds, memory


def machine(**extra) -> dict:
    """CPU model, core count, platform, Python, JAX version and backend (when JAX is loaded), 1-min load average."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    out = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average_1min": os.getloadavg()[0],
        "shared": "a machine shared with other jobs: compare ratios of one run, not absolute rates",
    }
    if "jax" in sys.modules:
        jax = sys.modules["jax"]
        out.update(jax=jax.__version__, backend=jax.default_backend(), device=str(jax.devices()[0]))
    return {**out, **extra}


def peak_rss_bytes() -> int:
    """The process's peak resident memory (bytes; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def command() -> str:
    """The command line of the script's run: ``python -m benchmarks NAME ARGS`` as last parsed (else ``sys.argv``)."""
    return " ".join(_COMMAND)


def write_json(path, results: dict, indent: int = 1) -> dict:
    """Write ``{"machine": ..., "command": ..., **results}`` to ``path`` (folders made); return what was written."""
    out = {"machine": machine(), "command": command(), **results}
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=indent) + "\n")
    return out


def markdown_table(header: list, rows: list) -> str:
    """A markdown table: one header row, a rule, then each row's cells as given (strings or numbers)."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(map(str, row)) + " |" for row in rows])


class Parser(argparse.ArgumentParser):
    """A script's parser: ``--out`` and ``--quick`` resolved together when the arguments are parsed.

    ``--out`` defaults to ``results/<name>`` and, with ``--quick``, to ``<name>`` in a fresh
    temporary folder (the committed results are not overwritten by a quick run). The parsed
    command is what :func:`write_json` records.
    """

    def __init__(self, doc: str, out: str, markdown: bool = False, quick: str = "tiny sizes"):
        super().__init__(
            prog=f"python -m benchmarks {pathlib.Path(out).stem}",
            description=doc.strip().splitlines()[0],
            epilog=doc,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        self.results_name = out
        self.add_argument("--out", help=f"the JSON results file (default results/{out}; with --quick, a temporary folder)")
        self.add_argument("--quick", action="store_true", help=f"{quick}: seconds, written to a temporary --out")
        if markdown:
            self.add_argument(
                "--markdown", action="store_true", help="print the tables of the --out file as markdown (docs/speed.md) and exit"
            )

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        argv = sys.argv[1:] if args is None else list(args)
        parsed = super().parse_args(argv, namespace)
        if parsed.out is None:
            folder = pathlib.Path(tempfile.mkdtemp(prefix="peridax-bench-")) if parsed.quick else RESULTS
            parsed.out = str(folder / self.results_name)
        _COMMAND[:] = ["python", "-m", "benchmarks", pathlib.Path(self.results_name).stem, *map(str, argv)]
        return parsed


def parser(doc: str, out: str, markdown: bool = False, quick: str = "tiny sizes") -> Parser:
    """A script's argument parser: its description (first line of ``doc``), ``--out`` (default
    ``results/<out>``), ``--quick`` (``quick`` says what it runs) and, with ``markdown``, a
    ``--markdown`` flag that prints the tables of ``--out``."""
    return Parser(doc, out, markdown, quick)


def beside(out, name: str) -> pathlib.Path:
    """The file ``name`` in the folder of the results file ``out`` (a figure, a second table)."""
    return pathlib.Path(out).parent / name


def save_figure(fig, path, dpi: int = 120) -> pathlib.Path:
    """Write a matplotlib figure to ``path`` (folders made) at ``dpi`` and close it."""
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only: no display is needed or opened)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextlib.contextmanager
def precision(x64: bool = True):
    """JAX's 64-bit mode set to ``x64`` inside the block and restored after (a script run in-process leaves it as found)."""
    import jax

    before = bool(jax.config.jax_enable_x64)
    jax.config.update("jax_enable_x64", x64)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", before)


def record_case(path, key: str, case: dict) -> dict:
    """Add one case (a script's arguments ``key``) to the ``cases`` of the results file ``path``, keeping the others."""
    cases = read_json(path).get("cases", {}) if pathlib.Path(path).exists() else {}
    return write_json(path, {"cases": cases | {key: case}})


def read_json(path) -> dict:
    """A results file written by :func:`write_json`."""
    return json.loads(pathlib.Path(path).read_text())


def a_a_check(seconds: float = 3.0, n: int = 1 << 20) -> dict:
    """Two identical calls timed together by :func:`interleaved` (an A/A test): the ratio of their best times.

    Any ratio a benchmark quotes from one run is this ratio's distance from 1 away from noise:
    the two calls do the same work (``np.exp`` of ``n`` float64 values, into the same kind of
    buffer), so ``A / A'`` departs from 1 only by the machine's load and the timer.
    """
    x = np.linspace(-1.0, 1.0, n)
    out_a, out_b = np.empty_like(x), np.empty_like(x)
    t = interleaved({"A": lambda: np.exp(x, out=out_a), "A'": lambda: np.exp(x, out=out_b)}, seconds)
    return {
        "values": n,
        "seconds": seconds,
        "times": t,
        "wall_ratio": t["A"]["wall_s"] / t["A'"]["wall_s"],
        "cpu_ratio": t["A"]["cpu_s"] / t["A'"]["cpu_s"],
    }


def main(argv=None) -> dict:
    """``python -m benchmarks harness``: the machine description and the A/A check, printed and written to JSON."""
    p = parser("The harness's own check: the machine and an A/A timing test.", "harness.json", quick="0.2 s of rounds")
    p.add_argument("--seconds", type=float, default=3.0, help="seconds of interleaved rounds (default 3)")
    args = p.parse_args(argv)
    check = a_a_check(0.2 if args.quick else args.seconds, 1 << 14 if args.quick else 1 << 20)
    print(json.dumps(machine(), indent=1))
    print(
        markdown_table(
            ["calls", "rounds of A", "A / A' wall", "A / A' CPU"],
            [[2, check["times"]["A"]["calls"], f"{check['wall_ratio']:.3f}", f"{check['cpu_ratio']:.3f}"]],
        )
    )
    return write_json(args.out, {"a_a_check": check})


if __name__ == "__main__":
    main()
