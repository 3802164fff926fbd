"""The benchmarks as one suite: listed by ``python -m benchmarks --list``, on the public API, each runnable ``--quick``.

The quick runs are in-process (each script's ``main(["--quick", "--out", tmp])``, sharing the
session's compiled programs) and write only under ``tmp``. Scripts whose quick run takes
minutes (child processes, many compiles) are marked ``slow`` and run only with
``PERIDAX_SLOW_BENCHMARKS=1``: the suite's budget cannot hold them.
"""

import ast
import importlib
import os
import pathlib
import subprocess
import sys

import jax
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
FOLDER = ROOT / "benchmarks"
SCRIPTS = sorted(p.stem for p in FOLDER.glob("*.py") if p.stem not in ("__init__", "__main__"))
PUBLIC_ROOTS = ("pdx", "peridax")
# quick runs of more than about 10 s on 2 cores (child processes, launched runs, many compiles); the others
# take 1-14 s each, about 60 s together at a load average of 4
SLOW = {
    "advise",
    "calibrate",
    "commit_rate",
    "compare",
    "convergence",
    "crack_speed",
    "distributed",
    "extremes",
    "fracture",
    "freund",
    "gradient",
    "jit_styles",
    "large_grid",
    "robustness",
    "strip",
    "sweep",
}
# ten to twenty seconds each: in the full suite, out of the quick subset (-m "not slow")
SECONDS = {"crackset", "health", "lefm_inequality", "pareto", "throughput"}
RUN_SLOW = os.environ.get("PERIDAX_SLOW_BENCHMARKS") == "1"
if str(ROOT) not in sys.path:  # the benchmarks package of this checkout, imported below as the command line does
    sys.path.insert(0, str(ROOT))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uses(source: str) -> list[str]:
    """Private peridax names a module's source reaches: imports of ``peridax._x``, ``peridax.sub._x`` or
    ``from peridax... import _x``, and attributes ``_x`` read or set through ``pdx``/``peridax`` (dunders allowed)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] == "peridax" and any(map(_private, a.name.split(".")))]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "peridax":
            parts = node.module.split(".") + [a.name for a in node.names]
            found += [f"from {node.module} import {a.name}" for a in node.names if any(map(_private, parts))]
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in PUBLIC_ROOTS:
                found.append(ast.unparse(node))
    return found


def test_the_scan_finds_private_names():
    """The scan below is not vacuous: each kind of private use is reported, public ones are not."""
    source = (
        "import peridax._bonds\nfrom peridax.integrate import _simulate\nfrom peridax._stencil import QUADRATURES\n"
        "import peridax as pdx\npdx.integrate._simulate._run = None\nx = pdx.__version__ + pdx.integrate.simulate.__doc__\n"
        "from peridax.batch import sweep\n"
    )
    assert private_uses(source) == [
        "peridax._bonds",
        "from peridax.integrate import _simulate",
        "from peridax._stencil import QUADRATURES",
        "pdx.integrate._simulate._run",
        "pdx.integrate._simulate",
    ]


@pytest.mark.parametrize("path", sorted(FOLDER.glob("*.py")), ids=lambda p: p.name)
def test_no_private_peridax_name(path):
    assert private_uses(path.read_text()) == []


def test_list_names_every_script_with_a_description():
    run = subprocess.run([sys.executable, "-m", "benchmarks", "--list"], cwd=ROOT, capture_output=True, text=True, check=True)
    listed = {line.split()[0]: line.split(None, 1)[1] for line in run.stdout.splitlines()[2:] if line.strip()}
    assert sorted(listed) == SCRIPTS and len(SCRIPTS) > 20
    assert all(len(description) > 20 for description in listed.values())


def test_every_results_file_is_cited():
    """Each file under benchmarks/results/ is named in the docs, the README or benchmarks/README.md."""
    pages = [ROOT / "README.md", FOLDER / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    text = "\n".join(p.read_text() for p in pages)
    files = [p.name for p in (FOLDER / "results").iterdir() if p.is_file()]
    assert len(files) > 20 and [name for name in files if name not in text] == []


def test_an_unknown_name_is_refused_with_the_list():
    run = subprocess.run([sys.executable, "-m", "benchmarks", "thruput"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 2 and "no script 'thruput'" in run.stderr and "throughput" in run.stderr


def test_importing_every_script_does_nothing():
    """Imported, no script runs, prints, writes or changes JAX's configuration (x64 stays off here)."""
    code = (
        "import importlib, jax, os\nbefore = dict(os.environ)\n"
        f"for name in {SCRIPTS!r}:\n    importlib.import_module('benchmarks.' + name)\n"
        "assert not jax.config.jax_enable_x64, 'x64 switched on at import'\n"
        "assert dict(os.environ) == before, 'the environment changed at import'\n"
    )
    results = sorted((p.name, p.stat().st_mtime_ns) for p in (FOLDER / "results").iterdir())
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout == ""
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (FOLDER / "results").iterdir()) == results


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            n,
            marks=[pytest.mark.slow, pytest.mark.skipif(not RUN_SLOW, reason="minutes: PERIDAX_SLOW_BENCHMARKS=1 runs it")],
        )
        if n in SLOW
        else pytest.param(n, marks=pytest.mark.slow)
        if n in SECONDS
        else n
        for n in SCRIPTS
    ],
)
def test_quick_run_in_process(name, tmp_path):
    """``main(["--quick", "--out", tmp])`` runs, writes its results under ``tmp`` only, and leaves x64 as it found it."""
    results = sorted((p.name, p.stat().st_mtime_ns) for p in (FOLDER / "results").iterdir())
    x64 = bool(jax.config.jax_enable_x64)
    out = tmp_path / f"{name}.json"
    importlib.import_module(f"benchmarks.{name}").main(["--quick", "--out", str(out)])
    assert any(tmp_path.glob("*.json"))
    assert bool(jax.config.jax_enable_x64) == x64
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (FOLDER / "results").iterdir()) == results
