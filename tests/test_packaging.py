"""Packaging seams: where ``import peridax`` resolves, and what the project declares.

A clone of the repository is a folder named ``peridax`` without ``__init__.py``. Run from the
folder that holds it, ``import peridax`` finds that folder first; Python takes it for an empty
namespace package unless a later ``sys.path`` entry holds the real package. The README's install
(``pip install -e . --config-settings editable_mode=strict``) links the package into ``build/``
and puts that folder on ``sys.path`` through a ``.pth`` file, as ``PYTHONPATH`` does; setuptools'
default editable install maps the package from ``sys.meta_path`` instead, after the path search,
and loses to the folder (the command line then says so, :func:`peridax.cli._usage.shadowing_folder`).
"""

import ast
import importlib.metadata
import re
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

import peridax as pdx
from peridax import cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def beside_a_clone(tmp_path) -> Path:
    """A folder holding a clone-like folder ``peridax``: the project's files at its top, no ``__init__.py``."""
    clone = tmp_path / "peridax"
    (clone / "tests").mkdir(parents=True)
    for name in ("pyproject.toml", "README.md"):
        (clone / name).write_text((ROOT / name).read_text())
    return tmp_path


def test_import_beside_a_clone_finds_the_package_this_session_imports(beside_a_clone):
    """In a subprocess with this session's environment (its PYTHONPATH or its install) and cwd beside the clone."""
    code = "import importlib.util; print(importlib.util.find_spec('peridax').origin)"
    done = subprocess.run([sys.executable, "-c", code], cwd=beside_a_clone, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    origin = done.stdout.strip()  # a namespace package has no origin: "None"
    assert origin != "None" and Path(origin).resolve() == Path(pdx.__file__).resolve()  # strict mode: a link to it
    version = subprocess.run(
        [sys.executable, "-m", "peridax", "--version"], cwd=beside_a_clone, capture_output=True, text=True, timeout=120
    )
    assert (version.returncode, version.stdout.strip()) == (0, f"peridax {pdx.__version__}"), version.stderr[-2000:]


def test_the_command_line_names_a_folder_that_shadows_the_package(beside_a_clone, monkeypatch, capsys):
    """``peridax`` (or ``python -m peridax``) under an empty namespace package: one clear error, before any import."""
    namespace = types.ModuleType("peridax")
    namespace.__path__ = [str(beside_a_clone / "peridax")]  # what the import system makes of the clone's folder
    monkeypatch.setitem(sys.modules, "peridax", namespace)
    assert cli.main(["scenes"]) == 2
    err = capsys.readouterr().err
    assert str(beside_a_clone / "peridax") in err and "editable_mode=strict" in err and "Traceback" not in err


def _third_party_imports() -> set[str]:
    """Top-level names of the modules imported anywhere in ``peridax/`` that are neither peridax's nor the standard library's."""
    names = set()
    for path in (ROOT / "peridax").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n != "peridax" and n not in sys.stdlib_module_names}


def _requirement_name(requirement: str) -> str:
    return re.split(r"[<>=!~;\[ ]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_module_the_package_imports_is_a_declared_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {_requirement_name(r) for r in project["dependencies"]}
    distributions = importlib.metadata.packages_distributions()
    imported = {name: {d.lower() for d in distributions.get(name, [name])} for name in _third_party_imports()}
    assert "jax" in imported and "scipy" in imported  # the scan reads the package
    undeclared = sorted(name for name, dists in imported.items() if not dists & declared)
    assert not undeclared, f"imported by peridax/ but not in [project] dependencies: {undeclared}"


def test_the_license_is_an_spdx_expression():
    """``license = "MIT"`` (PEP 639; a table is deprecated by setuptools >= 77, which the build requires)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert config["project"]["license"] == "MIT"
    assert "setuptools>=77" in config["build-system"]["requires"]
