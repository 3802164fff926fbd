"""The package's layout: the public top-level names are the agreed list, and no module is over 400 lines."""

import pathlib
import types

import numpy as np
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
SUBPACKAGES = ["batch", "calibration", "fracture", "integrate", "io", "limit", "materials", "scene"]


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
        ("simulate_chunks", "integrate.simulate_chunks"),
        ("stack_models", "batch.stack_models"),
        ("critical_stretch", "fracture.bond_critical_stretch"),
        ("build_scene", "scene.build"),
    ],
)
def test_names_that_moved_resolve_for_one_release_with_a_warning(old, new):
    module, _, attribute = new.rpartition(".")
    with pytest.warns(DeprecationWarning, match=f"peridax.{old} moved to peridax.{new}"):
        assert getattr(pdx, old) is getattr(getattr(pdx, module), attribute)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        pdx.no_such_name  # noqa: B018


def test_model_dispersion_is_a_deprecated_name_of_angular_frequency():
    """``Model.dispersion`` (wave vectors) and ``Material.dispersion`` (``|k|``) shared a name; the model's is renamed."""
    model = pdx.Model(pdx.Material(pdx.Exponential(1.0, 0.05), pdx.Linear(), horizon=0.25), pdx.Grid((8, 8), 0.125, "periodic"))
    k = np.array([[3.0, 1.0], [0.5, 0.0]])
    with pytest.warns(DeprecationWarning, match="angular_frequency"):
        old = model.dispersion(k)
    np.testing.assert_array_equal(np.asarray(old), np.asarray(model.angular_frequency(k)))
