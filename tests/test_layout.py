"""The package's layout: the public top-level names are the agreed list, and no module is over 400 lines."""

import pathlib
import types

import pytest

import peridax as pdx

ROOT = pathlib.Path(pdx.__file__).parent
LIMIT = 400  # lines (str.splitlines) of any .py file under peridax/
# modules over the limit today: split by the layout move, then drop the xfail below
OVER_LIMIT_TODAY = ["_calibrate.py", "_integrate.py", "io.py"]
# the public top level; to be cut to the contract by the layout move (the rest under pdx.fracture, pdx.calibration, pdx.limit)
PUBLIC_NAMES = [
    "AbstractInfluence", "AbstractPotential", "Arctan", "Bernstein", "CHECKS", "Calibration", "Constant", "Constants",
    "ConvergenceStudy", "Exponential", "Grid", "Identifiability", "Linear", "LocalModel", "Material", "MemoryEstimate",
    "ModeFrequencies", "Model", "Nucleation", "Polynomial", "Rational", "RunError", "SceneError", "Solution", "SweepResult",
    "arrival_time", "bond_elongation", "bond_history", "build_scene", "calibrate", "calibrate_by_arrival", "compiler_options",
    "constants", "convergence_study", "crack_length", "crack_opening", "critical_bonds", "critical_count", "critical_stretch",
    "damage", "eigenmode_solution", "horizon_sweep", "lefm_energy", "load_scene", "local_reference", "mode_frequencies",
    "mode_iii_edge_crack", "nucleation", "nucleation_plate", "nucleation_report", "opened_crack_energy", "pair_sweep",
    "parameter_sweep", "periodic_step", "shear_strength", "shear_stress", "simulate", "simulate_chunks", "simulate_decomposed",
    "stack_models", "standing_wave", "sweep", "sweep_memory", "track_crack", "unstable_area", "unstable_neighborhoods",
    "verlet_frequency", "wave_vector",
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


@pytest.mark.xfail(bool(OVER_LIMIT_TODAY), reason=f"over {LIMIT} lines before the layout move: {', '.join(OVER_LIMIT_TODAY)}", strict=True)
def test_no_module_over_400_lines():
    lines = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in ROOT.rglob("*.py")}
    over = {p: n for p, n in lines.items() if n > LIMIT}
    assert not over, f"modules over {LIMIT} lines: {over}"


def test_the_offenders_listed_are_the_offenders():
    """While the 400-line test is marked xfail, its list names exactly the modules over the limit."""
    over = sorted(str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py") if len(p.read_text().splitlines()) > LIMIT)
    assert over == sorted(OVER_LIMIT_TODAY)
