"""The package's layout: the public top-level names are the agreed list, and no module is over 400 lines."""

import ast
import importlib
import pathlib
import types

import pytest

import peridax as pdx

ROOT = pathlib.Path(pdx.__file__).parent
LIMIT = 400  # lines (str.splitlines) of any .py file under peridax/
# the public top level: the contract (the rest under pdx.integrate, pdx.batch, pdx.fracture, pdx.calibration, pdx.limit)
PUBLIC_NAMES = [
    "AbstractInfluence",
    "AbstractPotential",
    "Arctan",
    "Bernstein",
    "Constant",
    "Exponential",
    "Grid",
    "Linear",
    "Material",
    "Model",
    "Polynomial",
    "Rational",
    "RunError",
    "Solution",
    "calibrate",
    "compiler_options",
    "crack_length",
    "crack_set",
    "damage",
    "energy",
    "force",
    "horizon_sweep",
    "lefm_energy",
    "nucleation",
    "simulate",
    "unstable_neighborhoods",
]
SUBPACKAGES = [
    "advise",
    "batch",
    "calibration",
    "experiments",
    "fracture",
    "integrate",
    "io",
    "limit",
    "materials",
    "model",
    "scene",
]


def _public_names() -> set:
    """``pdx.__all__`` where defined, else the names of ``dir(pdx)`` that are neither private nor modules."""
    if hasattr(pdx, "__all__"):
        return set(pdx.__all__)
    return {n for n in dir(pdx) if not n.startswith("_") and not isinstance(getattr(pdx, n), types.ModuleType)}


def test_public_top_level_names_are_the_list():
    names = _public_names()
    assert len(PUBLIC_NAMES) == len(set(PUBLIC_NAMES))
    assert not names - set(PUBLIC_NAMES), f"new top-level names: {sorted(names - set(PUBLIC_NAMES))}"
    assert not set(PUBLIC_NAMES) - names, f"top-level names gone: {sorted(set(PUBLIC_NAMES) - names)}"
    if hasattr(pdx, "__all__"):
        assert all(hasattr(pdx, n) for n in pdx.__all__)


def test_every_module_is_a_python_file_found():
    """The scan below reads real modules (guards the 400-line test against an empty glob)."""
    assert (ROOT / "__init__.py").is_file() and len(list(ROOT.rglob("*.py"))) > 10


def _over_limit() -> list[str]:
    return sorted(str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py") if len(p.read_text().splitlines()) > LIMIT)


def test_no_module_over_400_lines():
    assert not _over_limit(), f"modules over {LIMIT} lines: {_over_limit()}"


def test_subpackages_are_reachable_from_the_top_level():
    assert all(isinstance(getattr(pdx, name), types.ModuleType) for name in SUBPACKAGES)


@pytest.mark.parametrize(
    "old, new",
    [
        ("simulate_chunks", "peridax.integrate.simulate_chunks"),
        ("critical_stretch", "peridax.fracture.bond_critical_stretch"),
        ("build_scene", "peridax.scene.build"),
        ("track_crack", "peridax.experiments.track_crack"),
        ("fracture.mode_iii_edge_crack", "peridax.experiments.mode_iii_edge_crack"),
        ("limit.recommend", "peridax.advise.recommend"),
        ("io.embedded_scenes", "peridax.scene.embedded_scenes"),
    ],
)
def test_a_name_that_moved_is_an_attribute_error_naming_its_place(old, new):
    *package, name = old.split(".")
    module = getattr(pdx, package[0]) if package else pdx
    with pytest.raises(AttributeError, match=f"has no attribute '{name}'; it moved to {new}$"):
        getattr(module, name)
    where, _, attribute = new.rpartition(".")
    assert hasattr(importlib.import_module(where), attribute)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'$"):
        pdx.no_such_name  # noqa: B018
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'$"):
        pdx.fracture.no_such_name  # noqa: B018


def test_model_dispersion_is_gone_angular_frequency_stays():
    """``Model.dispersion`` (wave vectors) and ``Material.dispersion`` (``|k|``) shared a name; the model's is ``angular_frequency``."""
    assert not hasattr(pdx.Model, "dispersion") and hasattr(pdx.Model, "angular_frequency")


# -- layers: each module imports only layers below its own, another package only through its face ----
# bottom to top; a module's layer is its first name under peridax (the core modules are listed by name)
CORE = {"_checks", "_units", "_compile", "_version", "_moved"}
LAYERS = "core model integrate batch fracture calibration limit scene experiments advise io plots cli".split()
LAYER_OF = {"materials": "calibration", "__main__": "cli", "_startup": "cli", **{name: "core" for name in CORE}}


def _module_name(path: pathlib.Path) -> str:
    parts = ["peridax", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _targets(path: pathlib.Path, node: ast.Import | ast.ImportFrom) -> list[str]:
    """The modules an import statement reads (``from .. import io`` reads ``peridax.io``, not the face)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]) if node.level else ""
    module = ".".join(p for p in (base, node.module) if p)
    if not module.startswith("peridax"):  # ``from jax import _src`` reads jax._src
        return [module, *(f"{module}.{a.name}" for a in node.names)]
    found = [f"{module}.{a.name}" for a in node.names if _is_module(f"{module}.{a.name}")]
    return found + ([module] if len(found) < len(node.names) else [])


def _is_module(name: str) -> bool:
    parts = name.split(".")
    if parts[0] != "peridax":
        return False
    path = ROOT.joinpath(*parts[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _imports() -> list[tuple[str, str]]:
    """Every (importer, imported) pair under peridax/, imports inside functions included."""
    edges = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                edges += [(_module_name(path), target) for target in _targets(path, node)]
    return edges


def _layer(module: str) -> str:
    """``top`` for the package face, else the layer of the first name under peridax."""
    parts = module.split(".")
    return "top" if len(parts) == 1 else LAYER_OF.get(parts[1], parts[1])


def test_every_module_has_a_layer():
    unknown = sorted({m for m, _ in _imports() if _layer(m) not in [*LAYERS, "top"]})
    assert not unknown, f"modules outside the layers {LAYERS}: {unknown}"


def test_imports_only_look_down():
    rank = {layer: i for i, layer in enumerate([*LAYERS, "top"])}
    up = sorted(
        f"{m} -> {t}"
        for m, t in _imports()
        if t.split(".")[0] == "peridax" and rank.get(_layer(t), -1) > rank.get(_layer(m), len(LAYERS))
    )
    assert not up, f"imports of a higher layer ({' < '.join(LAYERS)} < top):\n" + "\n".join(up)


def test_other_packages_only_through_their_face():
    """``peridax.<pkg>._private`` is read only inside ``<pkg>``; the core modules are shared by all."""
    private = sorted(
        f"{m} -> {t}"
        for m, t in _imports()
        if t.startswith("peridax.")
        and _layer(t) != "core"
        and any(p.startswith("_") for p in t.split(".")[2:])
        and m.split(".")[:2] != t.split(".")[:2]
    )
    assert not private, "imports of another package's private module:\n" + "\n".join(private)


def test_no_jax_internals():
    """``jax._src`` is private to jax and changes without notice."""
    found = sorted(f"{m} -> {t}" for m, t in _imports() if t.split(".")[:2] == ["jax", "_src"])
    assert not found, f"imports of jax._src: {found}"
